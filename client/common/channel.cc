#include "client/common/channel.h"
#include "core/common/text.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/client_interceptor.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

namespace reacq::client {
namespace {

StatusOr<std::string> ReadWholeFile(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("cannot read " + what + " " + path + ": " + std::strerror(errno));
  std::ostringstream s;
  s << in.rdbuf();
  if (s.str().empty()) return InvalidArgument(what + " " + path + " is empty");
  return s.str();
}

// A token is sent in an HTTP/2 header: visible ASCII only.
bool ValidToken(const std::string& token) {
  if (token.empty()) return false;
  for (const char c : token) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

// Adds `authorization: Bearer TOKEN` to the initial metadata of every call of the channel.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(std::string header) : header_(std::move(header)) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", header_);
    }
    methods->Proceed();
  }

 private:
  const std::string header_;
};

class TokenInterceptorFactory final : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(const std::string& token) : header_("Bearer " + token) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo* /*info*/) override {
    return new TokenInterceptor(header_);
  }

 private:
  const std::string header_;
};

}  // namespace

void AddChannelFlags(CLI::App* app, ChannelOptions* options) {
  app->add_option("--server", options->address, "the server");
  app->add_option("--tls-ca", options->tls_ca_file, "CA of the server's certificate");
  app->add_option("--tls-cert", options->tls_cert_file, "client certificate");
  app->add_option("--tls-key", options->tls_key_file, "client key");
  app->add_option("--tls-server-name", options->tls_server_name, "name in the certificate");
  app->add_option("--token-file", options->token_file, "token file");
}

std::string ChannelFlagsHelp() {
  return R"(  --tls-ca FILE          use TLS; FILE is the PEM CA that signed the server's certificate
  --tls-cert FILE        client certificate (PEM) for mutual TLS (with --tls-key)
  --tls-key FILE         private key (PEM) of --tls-cert
  --tls-server-name NAME name to verify in the server's certificate (default: the host of
                         --server)
  --token-file FILE      send the token in FILE as "authorization: Bearer ..." (default: the
                         environment variable REACQ_TOKEN, if set)
)";
}

StatusOr<std::string> ReadTokenFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read the token file " + path + ": " + std::strerror(errno));
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::vector<std::string> parts;
    for (std::string f; fields >> f;) parts.push_back(f);
    std::string token;
    if (parts.size() == 1) {
      token = parts[0];
    } else if (parts.size() == 2 && (parts[0] == "detect" || parts[0] == "admin")) {
      token = parts[1];  // a line of the server's --auth-tokens file
    } else {
      return InvalidArgument("token file " + path + ":" + std::to_string(number) +
                             ": expected one token (or 'scope token')");
    }
    if (!ValidToken(token)) {
      return InvalidArgument("token file " + path + ":" + std::to_string(number) +
                             ": the token has characters outside visible ASCII");
    }
    return token;
  }
  return InvalidArgument("token file " + path + " holds no token");
}

StatusOr<std::string> ResolveToken(const ChannelOptions& options) {
  if (!options.token_file.empty()) return ReadTokenFile(options.token_file);
  const char* env = std::getenv("REACQ_TOKEN");
  if (env == nullptr || env[0] == '\0') return std::string();
  const std::string token = Trim(env);
  if (!ValidToken(token)) {
    return InvalidArgument("REACQ_TOKEN has characters outside visible ASCII");
  }
  return token;
}

StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const ChannelOptions& options) {
  if (options.address.empty()) return InvalidArgument("the server address is empty");
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return InvalidArgument("--tls-cert and --tls-key go together (mutual TLS needs both)");
  }
  if (!options.tls_server_name.empty() && !options.tls()) {
    return InvalidArgument("--tls-server-name needs TLS (--tls-ca)");
  }
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls()) {
    grpc::SslCredentialsOptions ssl;
    if (!options.tls_ca_file.empty()) {
      StatusOr<std::string> ca = ReadWholeFile(options.tls_ca_file, "CA file");
      if (!ca.ok()) return ca.status();
      ssl.pem_root_certs = *ca;
    }
    if (!options.tls_cert_file.empty()) {
      StatusOr<std::string> cert = ReadWholeFile(options.tls_cert_file, "certificate file");
      if (!cert.ok()) return cert.status();
      StatusOr<std::string> key = ReadWholeFile(options.tls_key_file, "key file");
      if (!key.ok()) return key.status();
      ssl.pem_cert_chain = *cert;
      ssl.pem_private_key = *key;
    }
    credentials = grpc::SslCredentials(ssl);
  } else {
    credentials = grpc::InsecureChannelCredentials();
  }
  StatusOr<std::string> token = ResolveToken(options);
  if (!token.ok()) return token.status();

  grpc::ChannelArguments arguments;
  const int limit = static_cast<int>(options.max_message_bytes);
  arguments.SetMaxReceiveMessageSize(limit);
  arguments.SetMaxSendMessageSize(limit);
  if (!options.tls_server_name.empty()) {
    arguments.SetSslTargetNameOverride(options.tls_server_name);
  }
  if (options.own_connection) arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  if (token->empty()) return grpc::CreateCustomChannel(options.address, credentials, arguments);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<TokenInterceptorFactory>(*token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      options.address, credentials, arguments, std::move(interceptors));
}

std::string DescribeChannel(const ChannelOptions& options) {
  std::string out;
  if (!options.tls()) {
    out = "plaintext";
  } else if (options.tls_cert_file.empty()) {
    out = "TLS (CA " + (options.tls_ca_file.empty() ? "system" : options.tls_ca_file) + ")";
  } else {
    out = "mutual TLS (CA " + (options.tls_ca_file.empty() ? "system" : options.tls_ca_file) +
          ", certificate " + options.tls_cert_file + ")";
  }
  const char* env = std::getenv("REACQ_TOKEN");
  if (!options.token_file.empty()) {
    out += ", token from " + options.token_file;
  } else if (env != nullptr && env[0] != '\0') {
    out += ", token from REACQ_TOKEN";
  }
  return out;
}

}  // namespace reacq::client
