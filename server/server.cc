#include "server/server.h"

#include <arpa/inet.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/security/tls_certificate_provider.h>
#include <grpcpp/security/tls_credentials_options.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <utility>

#include "core/engine/reacquirer.h"
#include "grpc/health/v1/health.pb.h"
#include "server/service.h"

#ifndef REACQ_VERSION
#define REACQ_VERSION "unknown"
#endif

namespace reacq::server {

const char* ServerVersion() { return REACQ_VERSION; }

namespace {

Status CheckRange(const char* name, int64_t value, int64_t low, int64_t high) {
  if (value < low || value > high) {
    return InvalidArgument(std::string("limit ") + name + "=" + std::to_string(value) +
                           " is out of range [" + std::to_string(low) + ", " +
                           std::to_string(high) + "]");
  }
  return Status::Ok();
}

StatusOr<std::string> ReadPem(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgument("cannot read the " + what + " " + path);
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN ") == std::string::npos) {
    return InvalidArgument("the " + what + " " + path + " is not PEM");
  }
  return text.str();
}

std::string OpenSslError() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e == 0) return "unknown error";
  char buffer[256];
  ERR_error_string_n(e, buffer, sizeof(buffer));
  return buffer;
}

}  // namespace

bool IsLoopbackAddress(const std::string& listen_address) {
  if (listen_address.rfind("unix:", 0) == 0 || listen_address.rfind("unix-abstract:", 0) == 0) {
    return true;
  }
  std::string host;
  if (!listen_address.empty() && listen_address[0] == '[') {
    const size_t close = listen_address.find(']');
    if (close == std::string::npos) return false;
    host = listen_address.substr(1, close - 1);
  } else {
    const size_t colon = listen_address.rfind(':');
    host = listen_address.substr(0, colon);
  }
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    static const in6_addr loopback = IN6ADDR_LOOPBACK_INIT;
    return std::memcmp(&v6, &loopback, sizeof(v6)) == 0;
  }
  return false;
}

Status TlsOptions::Check() const {
  if (cert_file.empty() && key_file.empty() && client_ca_file.empty()) return Status::Ok();
  if (cert_file.empty() || key_file.empty()) {
    return InvalidArgument("TLS needs both --tls-cert and --tls-key");
  }
  if (reload_interval_s < 1 || reload_interval_s > 86400) {
    return InvalidArgument("tls_reload_interval_s=" + std::to_string(reload_interval_s) +
                           " is out of range [1, 86400]");
  }
  StatusOr<std::string> cert_pem = ReadPem(cert_file, "TLS certificate");
  if (!cert_pem.ok()) return cert_pem.status();
  StatusOr<std::string> key_pem = ReadPem(key_file, "TLS key");
  if (!key_pem.ok()) return key_pem.status();
  if (!client_ca_file.empty()) {
    StatusOr<std::string> ca_pem = ReadPem(client_ca_file, "TLS client CA");
    if (!ca_pem.ok()) return ca_pem.status();
  }
  BIO* cert_bio = BIO_new_mem_buf(cert_pem->data(), static_cast<int>(cert_pem->size()));
  X509* cert = PEM_read_bio_X509(cert_bio, nullptr, nullptr, nullptr);
  BIO_free(cert_bio);
  if (cert == nullptr) {
    return InvalidArgument("the TLS certificate " + cert_file +
                           " cannot be parsed: " + OpenSslError());
  }
  BIO* key_bio = BIO_new_mem_buf(key_pem->data(), static_cast<int>(key_pem->size()));
  EVP_PKEY* key = PEM_read_bio_PrivateKey(key_bio, nullptr, nullptr, nullptr);
  BIO_free(key_bio);
  if (key == nullptr) {
    X509_free(cert);
    return InvalidArgument(
        "the TLS key " + key_file +
        " cannot be parsed (an unencrypted PEM private key is needed): " + OpenSslError());
  }
  const bool match = X509_check_private_key(cert, key) == 1;
  ERR_clear_error();
  EVP_PKEY_free(key);
  X509_free(cert);
  if (!match) {
    return InvalidArgument("the TLS key " + key_file + " does not belong to the certificate " +
                           cert_file);
  }
  return Status::Ok();
}

Status CheckSecurity(const ServerOptions& options) {
  REACQ_RETURN_IF_ERROR(options.tls.Check());
  if (!options.tls.enabled() && !options.allow_insecure_network &&
      !IsLoopbackAddress(options.listen_address)) {
    return InvalidArgument(
        "refusing to listen on " + options.listen_address +
        " without TLS: that address is reachable from the network, and frames, object names and "
        "tokens would cross it in clear text. Give --tls-cert/--tls-key (scripts/"
        "make-dev-certs.sh makes a test set), listen on 127.0.0.1, or pass "
        "--allow-insecure-network on a network you trust");
  }
  return Status::Ok();
}

Status ServerLimits::Check() const {
  REACQ_RETURN_IF_ERROR(CheckRange("max_detect_streams", max_detect_streams, 1, 100000));
  REACQ_RETURN_IF_ERROR(CheckRange("max_watch_streams", max_watch_streams, 0, 100000));
  REACQ_RETURN_IF_ERROR(CheckRange("queue_depth", queue_depth, 1, 1000));
  REACQ_RETURN_IF_ERROR(CheckRange("max_image_width", max_image_width_px, 16, 65535));
  REACQ_RETURN_IF_ERROR(CheckRange("max_image_height", max_image_height_px, 16, 65535));
  REACQ_RETURN_IF_ERROR(CheckRange("max_message_bytes", max_message_bytes, 1024, 2147483647));
  REACQ_RETURN_IF_ERROR(CheckRange("frame_cache_per_camera", frame_cache_per_camera, 0, 10000));
  REACQ_RETURN_IF_ERROR(CheckRange("frame_cache_bytes", frame_cache_bytes, 0, int64_t{1} << 40));
  REACQ_RETURN_IF_ERROR(CheckRange("workers", workers, 0, 1024));
  REACQ_RETURN_IF_ERROR(CheckRange("watch_jpeg_quality", watch_jpeg_quality, 1, 100));
  REACQ_RETURN_IF_ERROR(CheckRange("max_concurrent_teach", max_concurrent_teach, 1, 1024));
  REACQ_RETURN_IF_ERROR(
      CheckRange("max_queued_bytes", max_queued_bytes, 1024 * 1024, int64_t{1} << 40));
  return Status::Ok();
}

int64_t WorstCaseRssBytes(const ServerLimits& limits, const EngineOptions& engine, int workers,
                          int64_t stored_keypoints, int64_t typical_request_bytes) {
  const double w = limits.max_image_width_px, h = limits.max_image_height_px;
  const int side = engine.features.max_working_side_px;
  const double scale = side > 0 && std::max(w, h) > side ? side / std::max(w, h) : 1.0;
  const double working_pixels = w * scale * h * scale;
  const double per_worker = w * h * 5 + kSiftBytesPerWorkingPixel * working_pixels;
  const double request = typical_request_bytes > 0
                             ? std::min<double>(typical_request_bytes, limits.max_message_bytes)
                             : static_cast<double>(limits.max_message_bytes);
  const double total =
      kBaseBytes + workers * per_worker + static_cast<double>(limits.max_queued_bytes) +
      (limits.max_detect_streams + limits.max_concurrent_teach) * request +
      static_cast<double>(limits.frame_cache_bytes) + 450.0 * static_cast<double>(stored_keypoints);
  return static_cast<int64_t>(total);
}

struct ReacqServer::Impl {
  ServerOptions options;
  std::unique_ptr<Reacquirer> engine;
  std::unique_ptr<ReacquisitionService> service;
  std::unique_ptr<grpc::Server> server;
  std::shared_ptr<grpc::experimental::CertificateProviderInterface> certificates;
  int port = 0;
  std::string address;

  std::mutex mutex;
  std::condition_variable done_cv;
  bool shutdown_started = false;
  bool shutdown_done = false;
};

ReacqServer::ReacqServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

ReacqServer::~ReacqServer() {
  Shutdown();
  Wait();
}

StatusOr<std::unique_ptr<ReacqServer>> ReacqServer::Start(const ServerOptions& options,
                                                          ObjectStore* store) {
  REACQ_RETURN_IF_ERROR(options.limits.Check());
  if (options.listen_address.empty()) return InvalidArgument("listen address is empty");
  REACQ_RETURN_IF_ERROR(CheckSecurity(options));
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(options.engine, store);
  if (!engine.ok()) return engine.status();
  impl->engine = std::move(*engine);
  impl->service = std::make_unique<ReacquisitionService>(impl->engine.get(), options);

  // Process-wide switches; they apply to servers built after them.
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  // gRPC's health service has no protobuf descriptors of its own: referencing ours links them
  // in, so that reflection can describe grpc.health.v1.Health too.
  static const google::protobuf::FileDescriptor* const health_file =
      grpc::health::v1::HealthCheckRequest::descriptor()->file();
  (void)health_file;

  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (options.tls.enabled()) {
    const TlsOptions& t = options.tls;
    impl->certificates = std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(
        t.key_file, t.cert_file, t.client_ca_file, static_cast<unsigned>(t.reload_interval_s));
    grpc::experimental::TlsServerCredentialsOptions tls_options(impl->certificates);
    tls_options.watch_identity_key_cert_pairs();
    if (!t.client_ca_file.empty()) {
      tls_options.watch_root_certs();
      tls_options.set_cert_request_type(GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    } else {
      tls_options.set_cert_request_type(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
    }
    credentials = grpc::experimental::TlsServerCredentials(tls_options);
  }
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, credentials, &impl->port);
  builder.RegisterService(impl->service.get());
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.limits.max_message_bytes));
  // Find dead peers (a robot that drove out of Wi-Fi) so that their streams end and free their
  // slots: ping after 60 s of silence, give up 20 s later.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60 * 1000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20 * 1000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10 * 1000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    if (impl->server) impl->server->Shutdown();
    impl->service->FinishShutdown();
    return Unavailable("cannot listen on " + options.listen_address +
                       " (address in use, or not a valid host:port?)");
  }
  const size_t colon = options.listen_address.rfind(':');
  impl->address = options.listen_address.substr(0, colon) + ":" + std::to_string(impl->port);
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus(true);
    health->SetServingStatus(v1::Reacquisition::service_full_name(), true);
  }
  std::string security = "plaintext";
  if (options.tls.enabled()) {
    security = options.tls.client_ca_file.empty() ? "tls" : "mutual-tls";
    security += " (files checked every " + std::to_string(options.tls.reload_interval_s) + " s)";
  }
  const std::string auth =
      options.tokens == nullptr
          ? std::string("none")
          : "tokens (" + std::to_string(options.tokens->count(Scope::kAdmin)) + " admin, " +
                std::to_string(options.tokens->count(Scope::kDetect)) + " detect)";
  spdlog::info(
      "listening: address={} security={} auth={} objects={} views={} store={} workers={} "
      "queue_depth={}",
      impl->address, security, auth, impl->engine->num_objects(), impl->engine->num_views(),
      options.store_description, impl->service->num_workers(), options.limits.queue_depth);
  if (!options.tls.enabled() && !IsLoopbackAddress(options.listen_address)) {
    spdlog::warn("serving {} without TLS (--allow-insecure-network)", impl->address);
  }
  if (options.tokens == nullptr && !IsLoopbackAddress(options.listen_address)) {
    spdlog::warn(
        "serving {} without --auth-tokens: anyone who reaches it can teach, rename "
        "and delete objects",
        impl->address);
  }
  return std::unique_ptr<ReacqServer>(new ReacqServer(std::move(impl)));
}

int ReacqServer::port() const { return impl_->port; }
std::string ReacqServer::address() const { return impl_->address; }
int ReacqServer::num_objects() const { return impl_->engine->num_objects(); }
ServerStats ReacqServer::stats() const { return impl_->service->stats(); }
Reacquirer* ReacqServer::engine() const { return impl_->engine.get(); }

struct StartingUpServer::Impl {
  std::unique_ptr<grpc::Server> server;
};

StartingUpServer::StartingUpServer(std::unique_ptr<Impl> impl, int port)
    : impl_(std::move(impl)), port_(port) {}

StartingUpServer::~StartingUpServer() {
  impl_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  impl_->server->Wait();
}

StatusOr<std::unique_ptr<StartingUpServer>> StartingUpServer::Start(const std::string& address) {
  grpc::EnableDefaultHealthCheckService(true);
  auto impl = std::make_unique<Impl>();
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort(address, grpc::InsecureServerCredentials(), &port);
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || port == 0) {
    if (impl->server) impl->server->Shutdown();
    return Unavailable("cannot listen on " + address);
  }
  if (grpc::HealthCheckServiceInterface* health = impl->server->GetHealthCheckService()) {
    health->SetServingStatus(false);
    health->SetServingStatus(v1::Reacquisition::service_full_name(), false);
  }
  return std::unique_ptr<StartingUpServer>(new StartingUpServer(std::move(impl), port));
}

Status ReacqServer::ReplaceTokens(std::shared_ptr<const TokenTable> tokens) {
  if (tokens == nullptr) return InvalidArgument("no token table: authentication stays on");
  spdlog::info("tokens replaced: {} admin, {} detect", tokens->count(Scope::kAdmin),
               tokens->count(Scope::kDetect));
  impl_->service->SetTokens(std::move(tokens));
  return Status::Ok();
}

void ReacqServer::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->shutdown_started) return;
    impl_->shutdown_started = true;
  }
  spdlog::info("shutting down: grace_s={}", impl_->options.shutdown_grace_s);
  if (grpc::HealthCheckServiceInterface* health = impl_->server->GetHealthCheckService()) {
    health->SetServingStatus(false);
  }
  impl_->service->BeginShutdown();
  const auto deadline =
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(impl_->options.shutdown_grace_s * 1000));
  impl_->server->Shutdown(deadline);
  impl_->service->FinishShutdown();
  impl_->server->Wait();
  spdlog::info("stopped");
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->shutdown_done = true;
  }
  impl_->done_cv.notify_all();
}

void ReacqServer::Wait() {
  std::unique_lock<std::mutex> lock(impl_->mutex);
  impl_->done_cv.wait(lock, [this] { return impl_->shutdown_done; });
}

}  // namespace reacq::server
