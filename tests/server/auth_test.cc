// Tokens and scopes (server/auth.h): the token file parser, the scope table, the check of one
// call's metadata, the loopback/TLS start-up rules, the configuration keys; then every RPC of
// reacq.v1 through a real in-process server with no token, a detect token and an admin token
// (sent by client/common's channel builder, as the programs do), plus health and reflection
// staying open.
#include "server/auth.h"

#include <gmock/gmock.h>
#include <google/protobuf/descriptor.h>
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <map>

#include "client/common/channel.h"
#include "client/common/status.h"
#include "core/engine/reacquirer.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/config.h"
#include "server/server.h"
#include "tests/server/test_util.h"

namespace reacq {
namespace {

using server::Scope;
using server::TokenTable;
using ::testing::HasSubstr;
using Outcome = server::TokenTable::Outcome;

const std::string kAdmin = "admin-0123456789abcdef";
const std::string kDetect = "detect-0123456789abcdef";

TokenTable Table() {
  StatusOr<TokenTable> t =
      TokenTable::Parse("admin " + kAdmin + "\ndetect " + kDetect + "\n", "tokens");
  EXPECT_TRUE(t.ok()) << t.status().ToString();
  return *t;
}

TEST(TokenFileTest, ParsesScopesCommentsAndBlankLines) {
  StatusOr<TokenTable> t = TokenTable::Parse(
      "# fleet tokens\n\n  admin   " + kAdmin + "  \n\t\ndetect " + kDetect + "\r\n# end\n",
      "tokens.txt");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->size(), 2u);
  EXPECT_EQ(t->count(Scope::kAdmin), 1u);
  EXPECT_EQ(t->count(Scope::kDetect), 1u);
}

TEST(TokenFileTest, BadLinesNameTheLineAndNeverTheToken) {
  struct Case {
    std::string text;
    std::string expected;
  };
  const std::string secret = "s3cr3t-0123456789abcdef";
  const std::vector<Case> cases = {
      {"admin " + kAdmin + "\nwriter " + secret + "\n", "t.txt:2: unknown scope 'writer'"},
      {"# c\n\nadmin\n", "t.txt:3: expected 'scope token'"},
      {"detect " + secret + " extra\n", "t.txt:1: expected 'scope token'"},
      {"admin short\n", "t.txt:1: the token is shorter than 16 characters"},
      {"admin " + secret + "\ndetect " + secret + "\n", "t.txt:2: this token is already listed"},
      {"Admin " + secret + "\n", "t.txt:1: unknown scope 'Admin'"},
      {"# only comments\n\n", "t.txt: no token"},
      {"", "t.txt: no token"},
  };
  for (const Case& c : cases) {
    StatusOr<TokenTable> t = TokenTable::Parse(c.text, "t.txt");
    ASSERT_FALSE(t.ok()) << c.text;
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(t.status().message(), HasSubstr(c.expected)) << c.text;
    EXPECT_THAT(t.status().message(), ::testing::Not(HasSubstr(secret))) << c.text;
  }
}

TEST(TokenFileTest, ControlCharactersInATokenAreRefused) {
  StatusOr<TokenTable> t =
      TokenTable::Parse(std::string("admin abcdefgh\x01ijklmnopqrs\n"), "t.txt");
  ASSERT_FALSE(t.ok());
  EXPECT_THAT(t.status().message(), HasSubstr("t.txt:1: the token has characters"));
}

TEST(TokenFileTest, AMissingFileIsNotFound) {
  StatusOr<TokenTable> t = TokenTable::Load("/nonexistent/reacq/tokens.txt");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(t.status().message(), HasSubstr("/nonexistent/reacq/tokens.txt"));
}

TEST(ScopeTableTest, EachRpcHasTheScopeOfTheIssue) {
  const std::map<std::string, Scope> expected = {
      {"Teach", Scope::kAdmin},        {"RenameObject", Scope::kAdmin},
      {"DeleteObject", Scope::kAdmin}, {"RegisterCamera", Scope::kAdmin},
      {"Detect", Scope::kDetect},      {"Watch", Scope::kDetect},
      {"QueryByName", Scope::kDetect}, {"ListObjects", Scope::kDetect},
      {"GetObject", Scope::kDetect},   {"GetServerInfo", Scope::kDetect},
  };
  for (const auto& [method, scope] : expected) {
    EXPECT_EQ(server::RequiredScope("/reacq.v1.Reacquisition/" + method), scope) << method;
  }
}

TEST(ScopeTableTest, EveryMethodOfTheServiceIsListedAndUnknownOnesNeedAdmin) {
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          v1::Reacquisition::service_full_name());
  ASSERT_NE(service, nullptr);
  ASSERT_GE(service->method_count(), 10);
  for (int i = 0; i < service->method_count(); ++i) {
    const std::string method =
        "/" + std::string(service->full_name()) + "/" + std::string(service->method(i)->name());
    EXPECT_TRUE(server::IsListedMethod(method)) << method << " has no scope in server/auth.cc";
  }
  EXPECT_FALSE(server::IsListedMethod("/reacq.v1.Reacquisition/DropEverything"));
  EXPECT_EQ(server::RequiredScope("/reacq.v1.Reacquisition/DropEverything"), Scope::kAdmin);
  EXPECT_EQ(server::RequiredScope("/reacq.v2.Reacquisition/Teach"), Scope::kAdmin);
}

TEST(TokenCheckTest, OutcomesByTokenAndScope) {
  const TokenTable t = Table();
  EXPECT_EQ(t.Check(false, "", Scope::kDetect), Outcome::kUnauthenticated);
  EXPECT_EQ(t.Check(false, "", Scope::kOpen), Outcome::kAllowed);
  EXPECT_EQ(t.Check(true, kDetect, Scope::kDetect), Outcome::kUnauthenticated);  // no "Bearer "
  EXPECT_EQ(t.Check(true, "Basic " + kDetect, Scope::kDetect), Outcome::kUnauthenticated);
  EXPECT_EQ(t.Check(true, "Bearer ", Scope::kDetect), Outcome::kUnauthenticated);
  EXPECT_EQ(t.Check(true, "Bearer " + kDetect + "x", Scope::kDetect), Outcome::kUnauthenticated);
  EXPECT_EQ(t.Check(true, "Bearer " + kDetect.substr(1), Scope::kDetect),
            Outcome::kUnauthenticated);
  EXPECT_EQ(t.Check(true, "Bearer " + kDetect, Scope::kDetect), Outcome::kAllowed);
  EXPECT_EQ(t.Check(true, "Bearer " + kDetect, Scope::kAdmin), Outcome::kPermissionDenied);
  EXPECT_EQ(t.Check(true, "Bearer " + kAdmin, Scope::kAdmin), Outcome::kAllowed);
  EXPECT_EQ(t.Check(true, "Bearer " + kAdmin, Scope::kDetect), Outcome::kAllowed);
}

TEST(TokenCheckTest, ConstantTimeEquals) {
  EXPECT_TRUE(server::ConstantTimeEquals("abc", "abc"));
  EXPECT_TRUE(server::ConstantTimeEquals("", ""));
  EXPECT_FALSE(server::ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(server::ConstantTimeEquals("abc", "ab"));
  EXPECT_FALSE(server::ConstantTimeEquals("ab", "abc"));
  EXPECT_FALSE(server::ConstantTimeEquals("abc", ""));
  EXPECT_FALSE(server::ConstantTimeEquals("", "abc"));
  EXPECT_FALSE(server::ConstantTimeEquals("abcabc", "abc"));  // a repeat is not a match
}

TEST(NetworkSafetyTest, LoopbackAddresses) {
  for (const char* a : {"127.0.0.1:50051", "127.1.2.3:0", "localhost:50051", "[::1]:50051",
                        "unix:/run/reacq.sock"}) {
    EXPECT_TRUE(server::IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", "192.168.1.20:50051", "robot.local:1",
                        "128.0.0.1:1", "[::2]:1", ":50051"}) {
    EXPECT_FALSE(server::IsLoopbackAddress(a)) << a;
  }
}

TEST(NetworkSafetyTest, NonLoopbackNeedsTlsOrTheExplicitFlag) {
  server::ServerOptions options;
  options.listen_address = "0.0.0.0:0";
  Status s = server::CheckSecurity(options);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("refusing to listen on 0.0.0.0:0 without TLS"));
  EXPECT_THAT(s.message(), HasSubstr("--allow-insecure-network"));
  options.allow_insecure_network = true;
  options.allow_no_auth = true;  // tokens are the next rule (below)
  EXPECT_TRUE(server::CheckSecurity(options).ok());
  options.allow_insecure_network = false;
  options.allow_no_auth = false;
  options.listen_address = "127.0.0.1:0";
  EXPECT_TRUE(server::CheckSecurity(options).ok());
  // Start() applies the same rule.
  options.listen_address = "0.0.0.0:0";
  auto started = server::ReacqServer::Start(options, nullptr);
  ASSERT_FALSE(started.ok());
  EXPECT_THAT(started.status().message(), HasSubstr("without TLS"));
}

// Issue 32: tokens are required on a network address (TLS alone only logged a warning).
TEST(NetworkSafetyTest, NonLoopbackNeedsTokensOrAllowNoAuth) {
  server::ServerOptions options;
  options.listen_address = "0.0.0.0:0";
  options.allow_insecure_network = true;
  Status s = server::CheckSecurity(options);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("refusing to listen on 0.0.0.0:0 without tokens"));
  EXPECT_THAT(s.message(), HasSubstr("--allow-no-auth"));
  options.tokens = std::make_shared<const TokenTable>(Table());
  EXPECT_TRUE(server::CheckSecurity(options).ok());
  options.tokens = nullptr;
  options.allow_no_auth = true;
  EXPECT_TRUE(server::CheckSecurity(options).ok());
  options.allow_no_auth = false;
  options.listen_address = "127.0.0.1:0";
  EXPECT_TRUE(server::CheckSecurity(options).ok()) << "loopback needs no tokens";
  options.listen_address = "0.0.0.0:0";
  auto started = server::ReacqServer::Start(options, nullptr);
  ASSERT_FALSE(started.ok());
  EXPECT_THAT(started.status().message(), HasSubstr("without tokens"));
}

// Issue 32: the metrics endpoint is plain HTTP without authentication: loopback unless
// metrics_allow_network.
TEST(NetworkSafetyTest, NonLoopbackMetricsNeedTheExplicitFlag) {
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  for (const char* m : {"0.0.0.0:9464", "[::]:9464", "192.168.1.20:0"}) {
    options.metrics_listen = m;
    Status s = server::CheckSecurity(options);
    ASSERT_FALSE(s.ok()) << m;
    EXPECT_THAT(s.message(), HasSubstr(std::string("refusing to serve metrics on ") + m));
    EXPECT_THAT(s.message(), HasSubstr("--metrics-allow-network"));
  }
  for (const char* m : {"127.0.0.1:0", ":9464", "9464", "[::1]:0", "localhost:0"}) {
    options.metrics_listen = m;
    EXPECT_TRUE(server::CheckSecurity(options).ok()) << m;
  }
  options.metrics_listen = "0.0.0.0:0";
  options.metrics_allow_network = true;
  EXPECT_TRUE(server::CheckSecurity(options).ok());
  options.metrics_allow_network = false;
  auto started = server::ReacqServer::Start(options, nullptr);
  ASSERT_FALSE(started.ok());
  EXPECT_THAT(started.status().message(), HasSubstr("--metrics-allow-network"));
}

TEST(NetworkSafetyTest, TlsFilesAreCheckedAtStart) {
  testing::TempDir dir;
  std::ofstream(dir.File("not.pem")) << "hello";
  server::ServerOptions options;
  options.tls.cert_file = dir.File("missing.crt");
  options.tls.key_file = dir.File("missing.key");
  EXPECT_THAT(server::CheckSecurity(options).message(), HasSubstr("cannot read"));
  options.tls.cert_file = dir.File("not.pem");
  options.tls.key_file = dir.File("not.pem");
  EXPECT_THAT(server::CheckSecurity(options).message(), HasSubstr("is not PEM"));
  options.tls.key_file = "";
  EXPECT_THAT(server::CheckSecurity(options).message(), HasSubstr("both --tls-cert and --tls-key"));
}

TEST(SecurityConfigTest, FileKeysAndFlags) {
  server::ServerConfig config;
  ASSERT_TRUE(server::ApplyConfigText("[server]\ntls_cert = /etc/reacq/server.crt\n"
                                      "tls_key = /etc/reacq/server.key\n"
                                      "tls_client_ca = /etc/reacq/ca.crt\n"
                                      "tls_reload_interval_s = 5\n"
                                      "auth_tokens = /etc/reacq/tokens.txt\n"
                                      "allow_insecure_network = false\n",
                                      "f.conf", &config)
                  .ok());
  EXPECT_EQ(config.tls.cert_file, "/etc/reacq/server.crt");
  EXPECT_EQ(config.tls.key_file, "/etc/reacq/server.key");
  EXPECT_EQ(config.tls.client_ca_file, "/etc/reacq/ca.crt");
  EXPECT_EQ(config.tls.reload_interval_s, 5);
  EXPECT_EQ(config.auth_tokens_path, "/etc/reacq/tokens.txt");
  EXPECT_FALSE(config.allow_insecure_network);
  Status bad =
      server::ApplyConfigText("[server]\nallow_insecure_network = maybe\n", "f.conf", &config);
  EXPECT_THAT(bad.message(), HasSubstr("f.conf:2"));
  bad = server::ApplyConfigText("[server]\ntls_reload_interval_s = 0\n", "f.conf", &config);
  EXPECT_THAT(bad.message(), HasSubstr("f.conf:2"));

  auto cl = server::ParseCommandLine({"--tls-cert", "a.crt", "--tls-key=a.key", "--tls-client-ca",
                                      "ca.crt", "--auth-tokens", "t.txt",
                                      "--allow-insecure-network", "--tls-reload-interval", "2"});
  ASSERT_TRUE(cl.ok()) << cl.status().ToString();
  EXPECT_EQ(cl->config.tls.cert_file, "a.crt");
  EXPECT_EQ(cl->config.tls.key_file, "a.key");
  EXPECT_EQ(cl->config.tls.client_ca_file, "ca.crt");
  EXPECT_EQ(cl->config.auth_tokens_path, "t.txt");
  EXPECT_TRUE(cl->config.allow_insecure_network);
  EXPECT_EQ(cl->config.tls.reload_interval_s, 2);
  EXPECT_THAT(server::ConfigToText(cl->config, EngineOptions::Defaults()),
              HasSubstr("auth_tokens = t.txt"));
  EXPECT_FALSE(cl->config.allow_no_auth);
  EXPECT_FALSE(cl->config.metrics_allow_network);

  // Issue 32's two switches: flags and file keys, printed back by --print-config.
  auto open = server::ParseCommandLine({"--allow-no-auth", "--metrics-allow-network"});
  ASSERT_TRUE(open.ok()) << open.status().ToString();
  EXPECT_TRUE(open->config.allow_no_auth);
  EXPECT_TRUE(open->config.metrics_allow_network);
  const std::string text = server::ConfigToText(open->config, EngineOptions::Defaults());
  EXPECT_THAT(text, HasSubstr("allow_no_auth = true"));
  EXPECT_THAT(text, HasSubstr("metrics_allow_network = true"));
  server::ServerConfig file;
  ASSERT_TRUE(server::ApplyConfigText("[server]\nallow_no_auth = yes\nmetrics_allow_network = 1\n",
                                      "f.conf", &file)
                  .ok());
  EXPECT_TRUE(file.allow_no_auth);
  EXPECT_TRUE(file.metrics_allow_network);
  bad = server::ApplyConfigText("[server]\nallow_no_auth = maybe\n", "f.conf", &file);
  EXPECT_THAT(bad.message(), HasSubstr("allow_no_auth must be true or false"));
}

TEST(ClientTokenTest, TokenFileAndEnvironment) {
  testing::TempDir dir;
  std::ofstream(dir.File("one.token")) << "# the admin token\n\n" << kAdmin << "\n";
  std::ofstream(dir.File("line.token")) << "detect " << kDetect << "\n";
  std::ofstream(dir.File("empty.token")) << "# nothing\n";
  std::ofstream(dir.File("bad.token")) << "a b c\n";
  client::ChannelOptions o;
  o.token_file = dir.File("one.token");
  EXPECT_EQ(*client::ResolveToken(o), kAdmin);
  o.token_file = dir.File("line.token");
  EXPECT_EQ(*client::ResolveToken(o), kDetect);
  o.token_file = dir.File("empty.token");
  EXPECT_THAT(client::ResolveToken(o).status().message(), HasSubstr("holds no token"));
  o.token_file = dir.File("bad.token");
  EXPECT_THAT(client::ResolveToken(o).status().message(), HasSubstr("bad.token:1"));
  o.token_file = "";
  setenv("REACQ_TOKEN", kDetect.c_str(), 1);
  EXPECT_EQ(*client::ResolveToken(o), kDetect);
  unsetenv("REACQ_TOKEN");
  EXPECT_EQ(*client::ResolveToken(o), "");
}

// ---- every RPC through a real server --------------------------------------------------------

class ScopeServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerOptions options = testing::TestServerOptions();
    options.tokens = std::make_shared<const TokenTable>(Table());
    server_ = testing::TestServer::Start(options, &store_);
    ASSERT_NE(server_, nullptr);
  }

  std::shared_ptr<grpc::Channel> Channel(const std::string& token) {
    client::ChannelOptions o;
    o.address = server_->address;
    if (!token.empty()) {
      o.token_file = dir_.File("t" + std::to_string(files_++));
      std::ofstream(o.token_file) << token << "\n";
    }
    auto channel = client::MakeChannel(o);
    EXPECT_TRUE(channel.ok()) << channel.status().ToString();
    return *channel;
  }

  // Calls `method` (its short name) on `channel`; returns the status code.
  grpc::StatusCode Call(const std::string& method, const std::shared_ptr<grpc::Channel>& channel) {
    auto stub = v1::Reacquisition::NewStub(channel);
    auto ctx = testing::ContextWithDeadline(method == "Watch" ? 1.0 : 30.0);
    if (method == "Teach") {
      v1::TeachResponse r;
      return stub->Teach(ctx.get(), v1::TeachRequest(), &r).error_code();
    }
    if (method == "RenameObject") {
      v1::ObjectInfo r;
      return stub->RenameObject(ctx.get(), v1::RenameObjectRequest(), &r).error_code();
    }
    if (method == "DeleteObject") {
      v1::DeleteObjectResponse r;
      return stub->DeleteObject(ctx.get(), v1::DeleteObjectRequest(), &r).error_code();
    }
    if (method == "RegisterCamera") {
      v1::RegisterCameraResponse r;
      return stub->RegisterCamera(ctx.get(), v1::RegisterCameraRequest(), &r).error_code();
    }
    if (method == "QueryByName") {
      v1::ObjectInfo r;
      return stub->QueryByName(ctx.get(), v1::QueryByNameRequest(), &r).error_code();
    }
    if (method == "ListObjects") {
      v1::ListObjectsResponse r;
      return stub->ListObjects(ctx.get(), v1::ListObjectsRequest(), &r).error_code();
    }
    if (method == "GetObject") {
      v1::ObjectInfo r;
      return stub->GetObject(ctx.get(), v1::GetObjectRequest(), &r).error_code();
    }
    if (method == "GetServerInfo") {
      v1::ServerInfo r;
      return stub->GetServerInfo(ctx.get(), v1::GetServerInfoRequest(), &r).error_code();
    }
    if (method == "Detect") {
      auto stream = stub->Detect(ctx.get());
      stream->WritesDone();
      v1::DetectResponse r;
      while (stream->Read(&r)) {
      }
      return stream->Finish().error_code();
    }
    if (method == "Watch") {
      v1::WatchRequest request;
      request.set_camera_id("scope-test");
      auto reader = stub->Watch(ctx.get(), request);
      v1::WatchResponse r;
      while (reader->Read(&r)) {
      }
      return reader->Finish().error_code();
    }
    ADD_FAILURE() << "no call for " << method;
    return grpc::StatusCode::UNKNOWN;
  }

  static bool AuthError(grpc::StatusCode c) {
    return c == grpc::StatusCode::UNAUTHENTICATED || c == grpc::StatusCode::PERMISSION_DENIED;
  }

  MemoryObjectStore store_;
  std::unique_ptr<testing::TestServer> server_;
  testing::TempDir dir_;
  int files_ = 0;
};

TEST_F(ScopeServerTest, EveryRpcWithoutATokenWithDetectAndWithAdmin) {
  const auto none = Channel("");
  const auto wrong = Channel("not-a-known-token-0123456789");
  const auto detect = Channel(kDetect);
  const auto admin = Channel(kAdmin);
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          v1::Reacquisition::service_full_name());
  ASSERT_NE(service, nullptr);
  for (int i = 0; i < service->method_count(); ++i) {
    const std::string method(service->method(i)->name());
    const Scope scope = server::RequiredScope("/reacq.v1.Reacquisition/" + method);
    SCOPED_TRACE(method + " needs " + server::ScopeName(scope));
    EXPECT_EQ(Call(method, none), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(Call(method, wrong), grpc::StatusCode::UNAUTHENTICATED);
    const grpc::StatusCode with_detect = Call(method, detect);
    if (scope == Scope::kAdmin) {
      EXPECT_EQ(with_detect, grpc::StatusCode::PERMISSION_DENIED);
    } else {
      EXPECT_FALSE(AuthError(with_detect)) << client::StatusCodeName(with_detect);
    }
    // Past the check, the (empty) request meets the usual validation instead.
    const grpc::StatusCode with_admin = Call(method, admin);
    EXPECT_FALSE(AuthError(with_admin)) << client::StatusCodeName(with_admin);
    std::printf("%-15s needs %-6s: none %s, detect %s, admin %s\n", method.c_str(),
                server::ScopeName(scope), client::StatusCodeName(Call(method, none)).c_str(),
                client::StatusCodeName(with_detect).c_str(),
                client::StatusCodeName(with_admin).c_str());
  }
}

TEST_F(ScopeServerTest, HealthAndReflectionStayOpen) {
  const auto none = Channel("");
  auto health = grpc::health::v1::Health::NewStub(none);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(v1::Reacquisition::service_full_name());
  grpc::health::v1::HealthCheckResponse response;
  auto ctx = testing::ContextWithDeadline(10);
  ASSERT_TRUE(health->Check(ctx.get(), request, &response).ok());
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  const std::string services = testing::ReflectionCall(none, std::string("\x3a\x01*", 3));
  EXPECT_THAT(services, HasSubstr("reacq.v1.Reacquisition"));
}

TEST_F(ScopeServerTest, AnAdminTokenTeachesAndADetectTokenDetects) {
  const std::string box = testing::ReadFileBytes(testing::SamplePath("box.png"));
  auto admin = v1::Reacquisition::NewStub(Channel(kAdmin));
  v1::TeachResponse taught;
  auto ctx = testing::ContextWithDeadline();
  const grpc::Status s =
      admin->Teach(ctx.get(), testing::TeachRequestFor(box, testing::BoxGesture(), "box"), &taught);
  ASSERT_TRUE(s.ok()) << s.error_message();
  auto detect = v1::Reacquisition::NewStub(Channel(kDetect));
  auto dctx = testing::ContextWithDeadline();
  auto stream = detect->Detect(dctx.get());
  ASSERT_TRUE(stream->Write(testing::DetectRequestFor(box, 1)));
  stream->WritesDone();
  v1::DetectResponse r;
  ASSERT_TRUE(stream->Read(&r));
  ASSERT_EQ(r.detections_size(), 1);
  EXPECT_EQ(r.detections(0).name(), "box");
  EXPECT_TRUE(stream->Finish().ok());
}

// Issue 32: Frame.calibration replaces the camera's calibration, which RegisterCamera guards with
// the admin scope; a detect token's frame carrying one is refused and changes nothing.
TEST_F(ScopeServerTest, ADetectTokenCannotChangeACalibration) {
  auto admin = v1::Reacquisition::NewStub(Channel(kAdmin));
  v1::RegisterCameraRequest camera;
  camera.set_camera_id("cam");
  camera.mutable_calibration()->set_fx(500);
  camera.mutable_calibration()->set_fy(500);
  camera.mutable_calibration()->set_cx(160);
  camera.mutable_calibration()->set_cy(110);
  v1::RegisterCameraResponse registered;
  auto rctx = testing::ContextWithDeadline();
  ASSERT_TRUE(admin->RegisterCamera(rctx.get(), camera, &registered).ok());

  const std::string box = testing::ReadFileBytes(testing::SamplePath("box.png"));
  // Sends one frame of camera "cam" with fx = `fx` (0: no calibration); the stream's status.
  auto detect_one = [&](const std::string& token, double fx) {
    auto stub = v1::Reacquisition::NewStub(Channel(token));
    auto ctx = testing::ContextWithDeadline();
    auto stream = stub->Detect(ctx.get());
    v1::DetectRequest request = testing::DetectRequestFor(box, 1, "cam");
    if (fx > 0) {
      v1::CameraCalibration* c = request.mutable_frame()->mutable_calibration();
      c->set_fx(fx);
      c->set_fy(fx);
      c->set_cx(100);
      c->set_cy(100);
    }
    EXPECT_TRUE(stream->Write(request));
    stream->WritesDone();
    v1::DetectResponse r;
    while (stream->Read(&r)) {
    }
    return stream->Finish();
  };
  auto fx_of_cam = [&] {
    const auto c = server_->server->engine()->CameraCalibrationOf("cam");
    return c ? c->fx : -1.0;
  };

  const grpc::Status refused = detect_one(kDetect, 900);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(refused.error_message(), HasSubstr("frame.calibration"));
  EXPECT_THAT(refused.error_message(), HasSubstr("admin"));
  EXPECT_EQ(fx_of_cam(), 500) << "a detect token's frame changed the calibration";

  // The same token without a calibration detects as before; an admin token's frame may set one.
  const grpc::Status plain = detect_one(kDetect, 0);
  EXPECT_TRUE(plain.ok()) << plain.error_message();
  EXPECT_EQ(fx_of_cam(), 500);
  const grpc::Status by_admin = detect_one(kAdmin, 900);
  EXPECT_TRUE(by_admin.ok()) << by_admin.error_message();
  EXPECT_EQ(fx_of_cam(), 900);
}

}  // namespace
}  // namespace reacq
