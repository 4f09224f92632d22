// reacq-tablet: a small web gateway between a tablet browser and a reacq-server. It serves one
// page (embedded in the binary), follows the camera's Watch stream (latest processed frame +
// detections; latest wins) and turns the page's requests into gRPC calls: Teach with a reference
// to the frame that was on screen, ListObjects, RenameObject, DeleteObject.
//
// HTTP API (JSON; errors are {"error": {"code": "ALREADY_EXISTS", "message": ..., "hint": ...}}
// with a matching HTTP status):
//   GET    /                            the page
//   POST   /api/login                   {"token"}: the login token -> {"csrf"} and a session
//                                       cookie (HttpOnly, SameSite=Strict)
//   POST   /api/logout                  ends the session
//   GET    /api/status                  gateway + server state
//   GET    /api/frame?after=V&wait_ms=T the latest frame's metadata and detections, waiting up to
//                                       T ms (<= 10000) for one newer than version V
//   GET    /api/frame/ID.jpg            the JPEG of a recent frame (the gateway keeps a few)
//   POST   /api/teach                   {"frame_id", "polygon": [[x,y],...], "name",
//                                        "add_view_to_existing"}
//   GET    /api/objects                 the objects
//   POST   /api/objects/ID/rename       {"name"}
//   DELETE /api/objects/ID
//
// Safety: every /api call but login needs the session cookie. Mutations (teach, rename,
// delete, logout) also need an X-CSRF-Token header equal to the session's, a same-origin request
// (Origin, if sent, must be this gateway's scheme://Host; Sec-Fetch-Site must not be
// cross-site) and, with a body, Content-Type: application/json: a form POST from another page
// fails every one of these. Bodies over --max-body-bytes get 413. The gateway calls the server
// with its own token (--token-file).
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <httplib.h>
#include <openssl/rand.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <deque>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include "client/common/channel.h"
#include "client/common/json.h"
#include "client/common/status.h"
#include "client/tablet/page.h"
#include "core/common/flags.h"
#include "core/common/numbers.h"
#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::tablet {
namespace {

namespace pb = ::reacq::v1;
using nlohmann::json;

void PrintUsage(std::ostream& out) {
  out << R"(Usage: reacq-tablet [options]
Serves the tablet page: a camera's live frames with the detected objects drawn and named; draw
a lasso around an object with a finger, stylus or mouse, name it (typed or spoken) and teach it;
rename and delete objects. Talks gRPC to a reacq-server; the frames are those a streamer
(reacq-stream) sends to the server for that camera.

Options:
  --server ADDR      the reacq-server (default 127.0.0.1:50051)
  --listen HOST:PORT where to serve the page (default 127.0.0.1:8080; port 0 = any free port,
                     printed on start; 0.0.0.0 to serve other machines, e.g. the tablet, which
                     needs --https-cert or --allow-insecure-network)
  --camera-id ID     the camera to show and teach on (default "default")
  --timeout S        deadline of each server call, seconds (default 20)
  --https-cert FILE  serve HTTPS with this PEM certificate chain (with --https-key)
  --https-key FILE   the PEM private key of --https-cert
  --login-token-file FILE
                     the login token the page asks for (first line of FILE); default: a random
                     token, printed on start
  --max-body-bytes N largest request body accepted; larger get 413 (default 1048576)
  --allowed-origin O another origin allowed to call the API (repeatable), e.g. the
                     https://name:port of a reverse proxy in front of the gateway
  --allow-insecure-network
                     allow a non-loopback --listen without HTTPS
)" << client::ChannelFlagsHelp()
      << R"(  (--token-file is the gateway's own token for the server: it needs the admin scope)
  -h, --help         this help

Then open http(s)://HOST:PORT/ on the tablet and type the login token once. Objects in the
API's JSON have the form of reacqctl --json.

)" << client::ExitCodesHelp();
}

struct Flags {
  client::ChannelOptions channel;  // --server, TLS to the server, its token
  std::string host = "127.0.0.1";
  int port = 8080;
  std::string camera_id = "default";
  double timeout_s = 20;
  std::string https_cert;
  std::string https_key;
  std::string login_token_file;
  size_t max_body_bytes = 1024 * 1024;
  std::vector<std::string> allowed_origins;
  bool allow_insecure_network = false;
};

// --listen HOST:PORT: "" or the error.
std::string ParseListen(const std::string& v, Flags* f) {
  const auto colon = v.rfind(':');
  if (colon == std::string::npos) return "--listen needs HOST:PORT, got \"" + v + "\"";
  int64_t port = -1;
  const std::string host = v.substr(0, colon);
  if (!ParseInt64(v.substr(colon + 1), &port) || port < 0 || port > 65535 || host.empty()) {
    return "--listen needs HOST:PORT with a port in 0..65535, got \"" + v + "\"";
  }
  f->host = host;
  f->port = static_cast<int>(port);
  return "";
}

// The flags (core/common/flags.h); std::nullopt to go on, else the exit code.
std::optional<int> ParseFlags(int argc, char** argv, Flags* f) {
  std::ostringstream usage;
  PrintUsage(usage);
  flags::Parser parser("reacq-tablet", usage.str());
  CLI::App& app = parser.app();
  client::AddChannelFlags(&app, &f->channel);
  app.add_option("--https-cert", f->https_cert);
  app.add_option("--https-key", f->https_key);
  app.add_option("--login-token-file", f->login_token_file);
  app.add_option("--allowed-origin", f->allowed_origins)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            if (v.rfind("http://", 0) == 0 || v.rfind("https://", 0) == 0) return "";
            return "needs http(s)://HOST[:PORT], got \"" + v + "\"";
          },
          "ORIGIN"));
  app.add_option("--max-body-bytes", f->max_body_bytes)
      ->check(flags::IntInRange(1024, int64_t{1} << 31));
  app.add_option("--camera-id", f->camera_id)->check(flags::NonEmpty());
  std::string listen;
  app.add_option("--listen", listen);
  app.add_option("--timeout", f->timeout_s)->check(flags::NumberAbove(0));
  app.add_flag("--allow-insecure-network", f->allow_insecure_network);
  parser.AddCheck([f, &listen]() -> std::string {
    if (!listen.empty()) {
      const std::string err = ParseListen(listen, f);
      if (!err.empty()) return err;
    }
    if (f->https_cert.empty() != f->https_key.empty()) {
      return "--https-cert and --https-key go together";
    }
    return "";
  });
  return parser.Parse(argc, argv, std::cout, std::cerr);
}

int HttpStatus(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      return 400;
    case grpc::StatusCode::UNAUTHENTICATED:  // the gateway's token: a server-side problem
    case grpc::StatusCode::PERMISSION_DENIED:
      return 502;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::ALREADY_EXISTS:
      return 409;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 422;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return 429;
    case grpc::StatusCode::UNAVAILABLE:
      return 503;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 504;
    default:
      return 500;
  }
}

// What the person can do about an error, in the page's words.
std::string Hint(grpc::StatusCode code, const std::string& message) {
  auto has = [&message](const char* s) { return message.find(s) != std::string::npos; };
  switch (code) {
    case grpc::StatusCode::FAILED_PRECONDITION:
      if (has("keypoint")) {
        return "Too little texture inside the lasso: draw around a larger or more textured region.";
      }
      return "The server refused this request in its current state.";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "That name is taken: choose another, or tick \"add as a new view\" to add this view "
             "to the existing object.";
    case grpc::StatusCode::NOT_FOUND:
      if (has("frame"))
        return "That frame is no longer on the server: draw again on a newer frame.";
      return "It no longer exists (deleted elsewhere?): the list is refreshed.";
    case grpc::StatusCode::INVALID_ARGUMENT:
      if (has("polygon") || has("gesture")) {
        return "Draw one simple loop (not crossing itself) inside the image.";
      }
      if (has("name")) return "Type a name for the object.";
      return "The request was malformed.";
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "The reacq-server is not reachable: is it running?";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "The server is at a limit: try again shortly.";
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      return "The gateway's own token is not accepted by the server: reacq-tablet needs "
             "--token-file with an admin token.";
    default:
      return "";
  }
}

void SendError(httplib::Response& res, int http_status, const std::string& code,
               const std::string& message, const std::string& hint) {
  res.status = http_status;
  res.set_content(json{{"error", {{"code", code}, {"message", message}, {"hint", hint}}}}.dump(),
                  "application/json");
}

void SendGrpcError(httplib::Response& res, const grpc::Status& s) {
  SendError(res, HttpStatus(s.error_code()), client::StatusCodeName(s.error_code()), s.error_message(),
            Hint(s.error_code(), s.error_message()));
}

void SendJson(httplib::Response& res, const json& body) {
  res.set_header("Cache-Control", "no-store");
  res.set_content(body.dump(), "application/json");
}

using client::ObjectJson;
using client::PolygonJson;
// The frame metadata the page reads: the shared DetectResponse form.
json ResultJson(const pb::DetectResponse& r) { return client::DetectResponseJson(r); }

// The camera's latest frames from the server's Watch stream. Keeps the last few JPEGs, so the
// page can fetch exactly the frame whose detections it shows, and teach on it.
class FrameFeed {
 public:
  struct Snapshot {
    uint64_t version = 0;
    uint64_t frame_id = 0;
    json meta;
  };

  FrameFeed(pb::Reacquisition::Stub* stub, std::string camera_id)
      : stub_(stub), camera_id_(std::move(camera_id)) {}

  void Start() {
    thread_ = std::thread([this] { Run(); });
  }
  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      if (context_) context_->TryCancel();
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

  // The latest frame newer than `after`, waiting up to `wait` for one; nullopt if none.
  std::optional<Snapshot> Next(uint64_t after, std::chrono::milliseconds wait) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, wait, [&] { return stop_ || (latest_ && latest_->version > after); });
    if (!latest_ || latest_->version <= after) return std::nullopt;
    return latest_;
  }

  std::optional<std::string> Jpeg(uint64_t frame_id) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [id, jpeg] : jpegs_) {
      if (id == frame_id) return jpeg;
    }
    return std::nullopt;
  }

  json State() {
    std::lock_guard<std::mutex> lock(mutex_);
    return {{"watch", watch_state_},
            {"frames_received", frames_received_},
            {"results_skipped", results_skipped_},
            {"latest_frame_id", latest_ ? latest_->frame_id : 0}};
  }

 private:
  static constexpr size_t kKeepJpegs = 24;

  void Run() {
    int failures = 0;
    while (true) {
      auto ctx = std::make_shared<grpc::ClientContext>();
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stop_) return;
        context_ = ctx;
      }
      pb::WatchRequest request;
      request.set_camera_id(camera_id_);
      auto reader = stub_->Watch(ctx.get(), request);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        watch_state_ = "watching camera \"" + camera_id_ + "\"";
      }
      pb::WatchResponse response;
      while (reader->Read(&response)) {
        failures = 0;
        Publish(response);
      }
      const grpc::Status s = reader->Finish();
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stop_) return;
        watch_state_ = "watch stream ended: " + client::StatusCodeName(s.error_code()) + ": " + s.error_message();
      }
      ++failures;
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::milliseconds(std::min(2000, 200 * failures)),
                   [&] { return stop_; });
    }
  }

  void Publish(const pb::WatchResponse& response) {
    std::lock_guard<std::mutex> lock(mutex_);
    Snapshot snap;
    snap.version = ++version_;
    snap.frame_id = response.result().frame_id();
    snap.meta = ResultJson(response.result());
    snap.meta["version"] = snap.version;
    snap.meta["has_image"] = !response.jpeg().empty();
    latest_ = snap;
    ++frames_received_;
    results_skipped_ += response.results_skipped();
    if (!response.jpeg().empty()) {
      jpegs_.emplace_back(snap.frame_id, response.jpeg());
      while (jpegs_.size() > kKeepJpegs) jpegs_.pop_front();
    }
    cv_.notify_all();
  }

  pb::Reacquisition::Stub* stub_;
  std::string camera_id_;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::shared_ptr<grpc::ClientContext> context_;
  std::optional<Snapshot> latest_;
  std::deque<std::pair<uint64_t, std::string>> jpegs_;
  uint64_t version_ = 0;
  uint64_t frames_received_ = 0;
  uint64_t results_skipped_ = 0;
  std::string watch_state_ = "connecting";
};

httplib::Server* g_server = nullptr;
void OnSignal(int) {
  if (g_server) g_server->stop();
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1" || host == "[::1]") return true;
  in_addr v4{};
  return inet_pton(AF_INET, host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
}

std::string RandomHex(size_t bytes) {
  std::vector<unsigned char> raw(bytes);
  if (RAND_bytes(raw.data(), static_cast<int>(raw.size())) != 1) {
    throw std::runtime_error("no random bytes from OpenSSL");
  }
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (const unsigned char b : raw) {
    out += kHex[b >> 4];
    out += kHex[b & 15];
  }
  return out;
}

// Equality whose time does not depend on where the strings differ.
bool ConstantTimeEquals(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ (b.empty() ? 0 : b[i % b.size()]));
  }
  return diff == 0;
}

std::string CookieValue(const httplib::Request& req, const std::string& name) {
  const std::string cookies = req.get_header_value("Cookie");
  size_t pos = 0;
  while (pos < cookies.size()) {
    size_t end = cookies.find(';', pos);
    if (end == std::string::npos) end = cookies.size();
    std::string item = cookies.substr(pos, end - pos);
    const size_t b = item.find_first_not_of(' ');
    item = b == std::string::npos ? "" : item.substr(b);
    if (item.rfind(name + "=", 0) == 0) return item.substr(name.size() + 1);
    pos = end + 1;
  }
  return "";
}

class Gateway {
 public:
  Gateway(const Flags& flags, std::shared_ptr<grpc::Channel> channel, std::string login_token)
      : flags_(flags),
        channel_(std::move(channel)),
        stub_(pb::Reacquisition::NewStub(channel_)),
        feed_(stub_.get(), flags.camera_id),
        login_token_(std::move(login_token)),
        https_(!flags.https_cert.empty()) {
    if (https_) {
      server_ =
          std::make_unique<httplib::SSLServer>(flags.https_cert.c_str(), flags.https_key.c_str());
    } else {
      server_ = std::make_unique<httplib::Server>();
    }
  }

  int Run() {
    if (!server_->is_valid()) {
      return Fail("cannot serve HTTPS with " + flags_.https_cert + " and " + flags_.https_key +
                  " (unreadable, not PEM, or the key does not match the certificate)");
    }
    server_->set_payload_max_length(flags_.max_body_bytes);
    server_->set_default_headers({{"X-Content-Type-Options", "nosniff"},
                                  {"X-Frame-Options", "DENY"},
                                  {"Referrer-Policy", "no-referrer"},
                                  {"Content-Security-Policy",
                                   "default-src 'self'; script-src 'self' 'unsafe-inline'; "
                                   "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
                                   "frame-ancestors 'none'; form-action 'none'"}});
    Routes();
    // SO_REUSEADDR only: httplib's default also sets SO_REUSEPORT, which would let the gateway
    // "bind" a port another server (even reacq-server) is listening on.
    server_->set_socket_options([](socket_t sock) {
      int yes = 1;
      setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, reinterpret_cast<const void*>(&yes), sizeof(yes));
    });
    int port = flags_.port;
    if (port == 0) {
      port = server_->bind_to_any_port(flags_.host);
      if (port <= 0) return Fail("cannot listen on " + flags_.host + ":0");
    } else if (!server_->bind_to_port(flags_.host, port)) {
      return Fail("cannot listen on " + flags_.host + ":" + std::to_string(port) +
                  " (in use? try another --listen port)");
    }
    feed_.Start();
    std::cout << "reacq-tablet: serving " << (https_ ? "https" : "http") << "://" << flags_.host
              << ":" << port << "/ (camera \"" << flags_.camera_id << "\", server "
              << flags_.channel.address << ", " << client::DescribeChannel(flags_.channel) << ")"
              << std::endl;
    g_server = server_.get();
    std::signal(SIGINT, OnSignal);
    std::signal(SIGTERM, OnSignal);
    const bool ok = server_->listen_after_bind();
    g_server = nullptr;
    feed_.Stop();
    return ok ? 0 : Fail("the HTTP server stopped with an error");
  }

 private:
  static int Fail(const std::string& message) {
    std::cerr << "reacq-tablet: " << message << "\n";
    return client::kExitFailed;
  }

  std::unique_ptr<grpc::ClientContext> Context() const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(flags_.timeout_s * 1000)));
    return ctx;
  }

  // ---- sessions and cross-site protection ----------------------------------------------------
  struct Session {
    std::string csrf;
    std::chrono::steady_clock::time_point last_used;
  };
  static constexpr size_t kMaxSessions = 64;
  static constexpr std::chrono::hours kSessionIdle{12};
  static constexpr const char* kCookie = "reacq_session";

  // The CSRF token of the request's session, or "" when it has none (expired, unknown, absent).
  std::string SessionCsrf(const httplib::Request& req) {
    const std::string id = CookieValue(req, kCookie);
    if (id.empty()) return "";
    std::lock_guard<std::mutex> lock(sessions_mutex_);
    const auto now = std::chrono::steady_clock::now();
    for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
      if (!ConstantTimeEquals(id, it->first)) continue;
      if (now - it->second.last_used > kSessionIdle) {
        sessions_.erase(it);
        return "";
      }
      it->second.last_used = now;
      return it->second.csrf;
    }
    return "";
  }

  // A same-origin request: Origin (when sent) is this gateway's or an allowed one, and the
  // browser does not report it as cross-site.
  bool SameOrigin(const httplib::Request& req, httplib::Response& res) const {
    const std::string host = req.get_header_value("Host");
    if (host.empty()) {
      SendError(res, 400, "INVALID_ARGUMENT", "no Host header", "");
      return false;
    }
    if (req.get_header_value("Sec-Fetch-Site") == "cross-site") {
      SendError(res, 403, "PERMISSION_DENIED", "cross-site request refused", "");
      return false;
    }
    if (req.has_header("Origin")) {
      const std::string origin = req.get_header_value("Origin");
      bool allowed = origin == std::string(https_ ? "https://" : "http://") + host;
      for (const std::string& o : flags_.allowed_origins) allowed = allowed || origin == o;
      if (!allowed) {
        SendError(res, 403, "PERMISSION_DENIED",
                  "request from another origin (" + origin + ") refused",
                  "Open the page from this gateway, or start it with --allowed-origin.");
        return false;
      }
    }
    return true;
  }

  static bool JsonContentType(const httplib::Request& req, httplib::Response& res) {
    std::string type = req.get_header_value("Content-Type");
    type = type.substr(0, type.find(';'));
    while (!type.empty() && type.back() == ' ') type.pop_back();
    for (char& c : type) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (type != "application/json") {
      SendError(res, 415, "INVALID_ARGUMENT", "the body must be Content-Type: application/json",
                "");
      return false;
    }
    return true;
  }

  // Any /api call but login: a session.
  bool Authenticated(const httplib::Request& req, httplib::Response& res) {
    if (SessionCsrf(req).empty()) {
      SendError(res, 401, "UNAUTHENTICATED", "log in first (POST /api/login with the token)",
                "Type the login token of this tablet gateway.");
      return false;
    }
    return true;
  }

  // A call that changes something: same origin, JSON body (when it has one), a session and its
  // CSRF token.
  bool MutationAllowed(const httplib::Request& req, httplib::Response& res, bool has_body) {
    if (!SameOrigin(req, res)) return false;
    if (has_body && !JsonContentType(req, res)) return false;
    const std::string csrf = SessionCsrf(req);
    if (csrf.empty()) {
      SendError(res, 401, "UNAUTHENTICATED", "log in first (POST /api/login with the token)",
                "Type the login token of this tablet gateway.");
      return false;
    }
    if (!ConstantTimeEquals(req.get_header_value("X-CSRF-Token"), csrf)) {
      SendError(res, 403, "PERMISSION_DENIED", "missing or wrong X-CSRF-Token", "Reload the page.");
      return false;
    }
    return true;
  }

  void Login(const httplib::Request& req, httplib::Response& res) {
    if (!SameOrigin(req, res) || !JsonContentType(req, res)) return;
    const auto body = ParseBody(req, res);
    if (!body) return;
    const json token = body->value("token", json());
    if (!token.is_string() || !ConstantTimeEquals(token.get<std::string>(), login_token_)) {
      // Slows guessing down; the token is random in the default set-up anyway.
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      std::cerr << "reacq-tablet: login refused from " << req.remote_addr << "\n";
      return SendError(res, 401, "UNAUTHENTICATED", "wrong login token",
                       "Type the token reacq-tablet printed on start (or of --login-token-file).");
    }
    const std::string id = RandomHex(32);
    Session session{RandomHex(32), std::chrono::steady_clock::now()};
    {
      std::lock_guard<std::mutex> lock(sessions_mutex_);
      while (sessions_.size() >= kMaxSessions) {
        auto oldest = sessions_.begin();
        for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
          if (it->second.last_used < oldest->second.last_used) oldest = it;
        }
        sessions_.erase(oldest);
      }
      sessions_[id] = session;
    }
    res.set_header("Set-Cookie", std::string(kCookie) + "=" + id +
                                     "; Path=/; HttpOnly; SameSite=Strict" +
                                     (https_ ? "; Secure" : ""));
    SendJson(res, json{{"csrf", session.csrf}});
  }

  void Logout(const httplib::Request& req, httplib::Response& res) {
    if (!MutationAllowed(req, res, /*has_body=*/false)) return;
    const std::string id = CookieValue(req, kCookie);
    std::lock_guard<std::mutex> lock(sessions_mutex_);
    sessions_.erase(id);
    res.set_header("Set-Cookie", std::string(kCookie) + "=; Path=/; Max-Age=0");
    SendJson(res, json{{"logged_out", true}});
  }

  static std::optional<json> ParseBody(const httplib::Request& req, httplib::Response& res) {
    try {
      json body = json::parse(req.body);
      if (!body.is_object()) throw std::runtime_error("not a JSON object");
      return body;
    } catch (const std::exception& e) {
      SendError(res, 400, "INVALID_ARGUMENT", std::string("malformed JSON body: ") + e.what(), "");
      return std::nullopt;
    }
  }

  void Routes() {
    server_->Post("/api/login",
                  [this](const httplib::Request& req, httplib::Response& res) { Login(req, res); });
    server_->Post("/api/logout", [this](const httplib::Request& req, httplib::Response& res) {
      Logout(req, res);
    });

    server_->Get("/", [](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      res.set_content(kPageHtml, "text/html; charset=utf-8");
    });

    server_->Get("/api/status", [this](const httplib::Request& req, httplib::Response& res) {
      if (!Authenticated(req, res)) return;
      json out = {{"server", flags_.channel.address},
                  {"camera_id", flags_.camera_id},
                  {"feed", feed_.State()}};
      pb::ServerInfo info;
      auto ctx = Context();
      ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
      const grpc::Status s = stub_->GetServerInfo(ctx.get(), pb::GetServerInfoRequest(), &info);
      if (s.ok()) {
        out["server_info"] = {{"version", info.version()},
                              {"api", info.api()},
                              {"num_objects", info.num_objects()},
                              {"store", info.store()}};
        out["server_reachable"] = true;
      } else {
        out["server_reachable"] = false;
        out["server_error"] = client::StatusCodeName(s.error_code()) + ": " + s.error_message();
      }
      SendJson(res, out);
    });

    server_->Get("/api/frame", [this](const httplib::Request& req, httplib::Response& res) {
      if (!Authenticated(req, res)) return;
      uint64_t after = 0;
      int wait_ms = 0;
      try {
        if (req.has_param("after")) after = std::stoull(req.get_param_value("after"));
        if (req.has_param("wait_ms")) wait_ms = std::stoi(req.get_param_value("wait_ms"));
      } catch (const std::exception&) {
        SendError(res, 400, "INVALID_ARGUMENT", "after and wait_ms must be integers", "");
        return;
      }
      wait_ms = std::clamp(wait_ms, 0, 10000);
      const auto snap = feed_.Next(after, std::chrono::milliseconds(wait_ms));
      if (!snap) {
        SendJson(res, json{{"frame", nullptr}, {"feed", feed_.State()}});
        return;
      }
      SendJson(res, json{{"frame", snap->meta}, {"feed", feed_.State()}});
    });

    server_->Get(R"(/api/frame/(\d+)\.jpg)",
                 [this](const httplib::Request& req, httplib::Response& res) {
                   if (!Authenticated(req, res)) return;
                   const auto jpeg = feed_.Jpeg(std::stoull(req.matches[1].str()));
                   if (!jpeg) {
                     SendError(res, 404, "NOT_FOUND",
                               "frame " + req.matches[1].str() + " is no longer kept", "");
                     return;
                   }
                   res.set_header("Cache-Control", "max-age=60");
                   res.set_content(*jpeg, "image/jpeg");
                 });

    server_->Post("/api/teach", [this](const httplib::Request& req, httplib::Response& res) {
      if (!MutationAllowed(req, res, /*has_body=*/true)) return;
      const auto body = ParseBody(req, res);
      if (!body) return;
      Teach(*body, res);
    });

    server_->Get("/api/objects", [this](const httplib::Request& req, httplib::Response& res) {
      if (!Authenticated(req, res)) return;
      pb::ListObjectsResponse list;
      auto ctx = Context();
      const grpc::Status s = stub_->ListObjects(ctx.get(), pb::ListObjectsRequest(), &list);
      if (!s.ok()) return SendGrpcError(res, s);
      json objects = json::array();
      for (const auto& o : list.objects()) objects.push_back(ObjectJson(o));
      SendJson(res, json{{"objects", objects}});
    });

    server_->Post(R"(/api/objects/(\d+)/rename)",
                  [this](const httplib::Request& req, httplib::Response& res) {
                    if (!MutationAllowed(req, res, /*has_body=*/true)) return;
                    const auto body = ParseBody(req, res);
                    if (!body) return;
                    pb::RenameObjectRequest request;
                    request.set_id(std::stoll(req.matches[1].str()));
                    request.set_new_name(body->value("name", ""));
                    pb::ObjectInfo info;
                    auto ctx = Context();
                    const grpc::Status s = stub_->RenameObject(ctx.get(), request, &info);
                    if (!s.ok()) return SendGrpcError(res, s);
                    SendJson(res, json{{"object", ObjectJson(info)}});
                  });

    server_->Delete(R"(/api/objects/(\d+))",
                    [this](const httplib::Request& req, httplib::Response& res) {
                      if (!MutationAllowed(req, res, /*has_body=*/false)) return;
                      pb::DeleteObjectRequest request;
                      request.set_id(std::stoll(req.matches[1].str()));
                      pb::DeleteObjectResponse response;
                      auto ctx = Context();
                      const grpc::Status s = stub_->DeleteObject(ctx.get(), request, &response);
                      if (!s.ok()) return SendGrpcError(res, s);
                      SendJson(res, json{{"deleted", ObjectJson(response.object())}});
                    });

    server_->set_exception_handler(
        [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
          std::string what = "unexpected error";
          try {
            std::rethrow_exception(ep);
          } catch (const std::exception& e) {
            what = e.what();
          } catch (...) {
          }
          SendError(res, 500, "INTERNAL", "reacq-tablet: " + what, "");
        });
  }

  void Teach(const json& body, httplib::Response& res) {
    pb::TeachRequest request;
    std::string name = body.value("name", "");
    const auto b = name.find_first_not_of(" \t\r\n");
    const auto e = name.find_last_not_of(" \t\r\n");
    name = b == std::string::npos ? "" : name.substr(b, e - b + 1);
    if (name.empty()) {
      return SendError(res, 400, "INVALID_ARGUMENT", "the object has no name",
                       "Type (or say) a name for the object.");
    }
    if (!body.contains("polygon") || !body["polygon"].is_array() || body["polygon"].size() < 3) {
      return SendError(res, 400, "INVALID_ARGUMENT", "the lasso has fewer than 3 points",
                       "Draw a loop around the object on the image.");
    }
    if (!body.contains("frame_id") || !body["frame_id"].is_number_unsigned()) {
      return SendError(res, 400, "INVALID_ARGUMENT", "no frame_id: which frame was on screen?",
                       "Wait for the camera image, then draw on it.");
    }
    request.set_name(name);
    request.set_add_view_to_existing(body.value("add_view_to_existing", false));
    try {
      for (const auto& p : body["polygon"]) {
        auto* point = request.mutable_gesture()->add_points();
        point->set_x(p.at(0).get<double>());
        point->set_y(p.at(1).get<double>());
      }
    } catch (const std::exception&) {
      return SendError(res, 400, "INVALID_ARGUMENT", "polygon must be [[x, y], ...] numbers", "");
    }
    const uint64_t frame_id = body["frame_id"].get<uint64_t>();
    request.mutable_frame_ref()->set_camera_id(flags_.camera_id);
    request.mutable_frame_ref()->set_frame_id(frame_id);
    pb::TeachResponse response;
    auto ctx = Context();
    grpc::Status s = stub_->Teach(ctx.get(), request, &response);
    bool sent_copy = false;
    if (s.error_code() == grpc::StatusCode::NOT_FOUND &&
        s.error_message().find("frame") != std::string::npos) {
      // The server no longer holds that frame: teach on the gateway's copy of it (the same
      // pixels as displayed, re-encoded by the server for the Watch stream).
      if (const auto jpeg = feed_.Jpeg(frame_id)) {
        pb::Frame* frame = request.mutable_frame();
        frame->set_camera_id(flags_.camera_id);
        frame->mutable_image()->set_encoded(*jpeg);
        auto retry = Context();
        s = stub_->Teach(retry.get(), request, &response);
        sent_copy = true;
      }
    }
    if (!s.ok()) return SendGrpcError(res, s);
    SendJson(res, json{{"object", ObjectJson(response.object())},
                       {"view_id", response.view_id()},
                       {"num_keypoints", response.num_keypoints()},
                       {"frame_id", frame_id},
                       {"sent_frame_copy", sent_copy}});
  }

  const Flags& flags_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Reacquisition::Stub> stub_;
  FrameFeed feed_;
  const std::string login_token_;
  const bool https_;
  std::unique_ptr<httplib::Server> server_;
  std::mutex sessions_mutex_;
  std::map<std::string, Session> sessions_;
};

}  // namespace
}  // namespace reacq::tablet

int main(int argc, char** argv) {
  reacq::tablet::Flags flags;
  if (const std::optional<int> exit = reacq::tablet::ParseFlags(argc, argv, &flags)) return *exit;
  if (flags.https_cert.empty() && !flags.allow_insecure_network &&
      !reacq::tablet::IsLoopbackHost(flags.host)) {
    std::cerr << "reacq-tablet: refusing to serve " << flags.host
              << " without HTTPS: the login token and the session would cross the network in "
                 "clear text. Give --https-cert/--https-key (scripts/make-dev-certs.sh), listen "
                 "on 127.0.0.1, or pass --allow-insecure-network on a network you trust\n";
    return reacq::client::kExitFailed;
  }
  std::string login_token;
  if (!flags.login_token_file.empty()) {
    auto token = reacq::client::ReadTokenFile(flags.login_token_file);
    if (!token.ok()) {
      std::cerr << "reacq-tablet: --login-token-file: " << token.status().message() << "\n";
      return reacq::client::kExitFailed;
    }
    login_token = *token;
  } else {
    login_token = reacq::tablet::RandomHex(16);
    std::cout << "reacq-tablet: login token (type it on the tablet once): " << login_token
              << std::endl;
  }
  auto channel = reacq::client::MakeChannel(flags.channel);
  if (!channel.ok()) {
    std::cerr << "reacq-tablet: " << channel.status().message() << "\n";
    return reacq::client::kExitFailed;
  }
  return reacq::tablet::Gateway(flags, *channel, login_token).Run();
}
