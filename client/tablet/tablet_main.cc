// reacq-tablet: a small web gateway between a tablet browser and a reacq-server. It serves one
// page (embedded in the binary), follows the camera's Watch stream (latest processed frame +
// detections; latest wins) and turns the page's requests into gRPC calls: Teach with a reference
// to the frame that was on screen, ListObjects, RenameObject, DeleteObject.
//
// HTTP API (JSON; errors are {"error": {"code": "ALREADY_EXISTS", "message": ..., "hint": ...}}
// with a matching HTTP status):
//   GET    /, /app.js, /app.css         the page
//   POST   /api/login                   {"token"}: a user's login token -> {"csrf", "user"} and a
//                                       session cookie (HttpOnly, SameSite=Strict)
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
// Safety (issue 32): HTTP is served by client/tablet/http_server.h, bounded in header bytes and
// fields, body bytes (chunked too), connections and time per request. Every request's Host must
// be an IP address, localhost or an --allowed-host (DNS rebinding). Every /api call but login
// needs the session cookie. Mutations (login, teach, rename, delete, logout) need an Origin equal
// to this gateway's scheme://Host or an --allowed-origin (a request with none is refused), a
// Sec-Fetch-Site that is not cross-site and, with a body, Content-Type: application/json; all but
// login also need an X-CSRF-Token header equal to the session's. A form POST from another page
// fails every one of these. Logins are per user (--users-file), with a backoff per client
// address after failed ones; teach, rename and delete are written to the audit log with the
// user, and the user's name goes to the server as gRPC metadata (reacq-user), which logs it. The
// gateway calls the server with its own token (--token-file).
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <openssl/rand.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <deque>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/common/channel.h"
#include "client/common/json.h"
#include "client/common/status.h"
#include "client/tablet/http_server.h"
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
  --https-cert FILE  serve HTTPS (TLS 1.2 or later, with HSTS) with this PEM certificate chain
                     (with --https-key); both files are checked for changes every
                     --tls-reload-interval seconds and reloaded for new connections
  --https-key FILE   the PEM private key of --https-cert
  --tls-reload-interval S
                     how often the HTTPS files are checked for changes (default 60; 1..86400)
  --users-file FILE  the people who may log in: lines "NAME TOKEN" ('#' comments); each TOKEN
                     at least 16 visible characters, different from the others and from the
                     gateway's own token for the server. NAME goes to the audit log and the server
  --login-token-file FILE
                     one login token (first line of FILE; at least 16 characters), for the user
                     "tablet"; without this and --users-file, a random token is written to a new
                     file (mode 0600, removed on exit) whose path is printed. Tokens are never
                     printed
  --audit-log FILE   append each teach, rename and delete (time, user, client address, object,
                     result) to FILE as a JSON line (default: to stderr, prefixed "audit:")
  --allowed-host NAME
                     a host name the page may be reached by (repeatable), e.g. tablet.site.lan:
                     a request whose Host is another name is refused (421), which defeats DNS
                     rebinding. IP addresses and localhost are always accepted
  --allowed-origin O another origin allowed to call the API (repeatable), e.g. the
                     https://name:port of a reverse proxy in front of the gateway
  --max-body-bytes N largest request body accepted, chunked too; larger get 413 (default
                     1048576). A login's body is limited to 4096 bytes, and any other body
                     needs a session (else 401 before it is read)
  --max-header-bytes N
                     largest request line + header accepted; larger get 431 (default 16384)
  --max-header-count N
                     most header fields accepted; more get 431 (default 64)
  --max-connections N
                     most open connections (default 128); at the limit a new one closes the
                     connection that has waited longest for its request
  --request-timeout S
                     a request (header and body; the TLS handshake too) must arrive within S
                     seconds, else the connection is closed (408 if begun) (default 10)
  --allow-insecure-network
                     allow a non-loopback --listen without HTTPS
)" << client::ChannelFlagsHelp()
      << R"(  (--token-file is the gateway's own token for the server: it needs the admin scope)
  -h, --help         this help

Then open http(s)://HOST:PORT/ on the tablet and type a login token once. Objects in the API's
JSON have the form of reacqctl --json.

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
  int tls_reload_interval_s = 60;
  std::string users_file;
  std::string login_token_file;
  std::string audit_log;
  size_t max_body_bytes = 1024 * 1024;
  size_t max_header_bytes = 16384;
  size_t max_header_count = 64;
  size_t max_connections = 128;
  double request_timeout_s = 10;
  std::vector<std::string> allowed_hosts;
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

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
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
  app.add_option("--tls-reload-interval", f->tls_reload_interval_s)
      ->check(flags::IntInRange(1, 86400));
  app.add_option("--users-file", f->users_file);
  app.add_option("--login-token-file", f->login_token_file);
  app.add_option("--audit-log", f->audit_log);
  app.add_option("--allowed-host", f->allowed_hosts)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            if (v.empty() || v.find_first_of("/ \t@") != std::string::npos) {
              return "needs a host name (optionally NAME:PORT), got \"" + v + "\"";
            }
            v = Lower(v);
            return "";
          },
          "NAME"));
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
  app.add_option("--max-header-bytes", f->max_header_bytes)
      ->check(flags::IntInRange(1024, 1 << 20));
  app.add_option("--max-header-count", f->max_header_count)->check(flags::IntInRange(8, 1000));
  app.add_option("--max-connections", f->max_connections)->check(flags::IntInRange(4, 10000));
  app.add_option("--request-timeout", f->request_timeout_s)->check(flags::NumberAbove(0));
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
    if (!f->users_file.empty() && !f->login_token_file.empty()) {
      return "--users-file and --login-token-file exclude each other";
    }
    if (f->request_timeout_s > 3600) return "--request-timeout must be at most 3600 s";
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

  // The latest frame newer than `after`, or nullopt.
  std::optional<Snapshot> Newer(uint64_t after) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!latest_ || latest_->version <= after) return std::nullopt;
    return latest_;
  }

  // Calls `wake` (on the feed's thread) when a frame newer than `after` arrives, as long as
  // `alive` has not expired; false (and no call) when one is already there. Does not block: the
  // long poll of /api/frame waits on a timer, not on a thread.
  bool WakeOnNewer(uint64_t after, std::weak_ptr<void> alive, std::function<void()> wake) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (latest_ && latest_->version > after) return false;
    waiters_.erase(std::remove_if(waiters_.begin(), waiters_.end(),
                                  [](const Waiter& w) { return w.alive.expired(); }),
                   waiters_.end());
    waiters_.push_back({std::move(alive), std::move(wake)});
    return true;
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
        watch_state_ = "watch stream ended: " + client::StatusCodeName(s.error_code()) + ": " +
                       s.error_message();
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
    for (const Waiter& w : waiters_) {
      if (!w.alive.expired()) w.wake();
    }
    waiters_.clear();
  }

  struct Waiter {
    std::weak_ptr<void> alive;
    std::function<void()> wake;
  };

  pb::Reacquisition::Stub* stub_;
  std::string camera_id_;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::shared_ptr<grpc::ClientContext> context_;
  std::optional<Snapshot> latest_;
  std::deque<std::pair<uint64_t, std::string>> jpegs_;
  std::vector<Waiter> waiters_;
  uint64_t version_ = 0;
  uint64_t frames_received_ = 0;
  uint64_t results_skipped_ = 0;
  std::string watch_state_ = "connecting";
};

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

// ---- accounts ----------------------------------------------------------------------------------
struct User {
  std::string name;
  std::string token;
};

constexpr size_t kMinTokenChars = 16;  // as the server requires of its own tokens

bool VisibleAscii(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c > ' ' && c < 127; });
}

// Checks one login token; "" or what is wrong with it (never the token itself).
std::string TokenProblem(const std::string& token, const std::string& gateway_token) {
  if (!VisibleAscii(token)) return "the token has characters outside visible ASCII";
  if (token.size() < kMinTokenChars) {
    return "the token is " + std::to_string(token.size()) + " characters; at least " +
           std::to_string(kMinTokenChars) + " are needed";
  }
  if (!gateway_token.empty() && token == gateway_token) {
    return "the token is the gateway's own token for the server (--token-file): a login token "
           "must be one of its own";
  }
  return "";
}

// --users-file: lines "NAME TOKEN". The error names the file and line, never the token.
StatusOr<std::vector<User>> ReadUsersFile(const std::string& path,
                                          const std::string& gateway_token) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read the users file " + path);
  std::vector<User> users;
  std::set<std::string> names, tokens;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = path + ":" + std::to_string(number) + ": ";
    std::istringstream fields(line);
    std::vector<std::string> parts;
    for (std::string f; fields >> f;) parts.push_back(f);
    if (parts.empty() || parts[0][0] == '#') continue;
    if (parts.size() != 2) return InvalidArgument(where + "expected \"NAME TOKEN\"");
    if (parts[0] == "admin" || parts[0] == "detect") {
      return InvalidArgument(where + "\"" + parts[0] +
                             "\" looks like a line of the server's --auth-tokens file: "
                             "give each person a token of their own");
    }
    if (!VisibleAscii(parts[0]) || parts[0].size() > 64) {
      return InvalidArgument(where + "the name must be 1..64 visible ASCII characters");
    }
    if (const std::string problem = TokenProblem(parts[1], gateway_token); !problem.empty()) {
      return InvalidArgument(where + problem);
    }
    if (!names.insert(parts[0]).second) {
      return InvalidArgument(where + "the name " + parts[0] + " is listed twice");
    }
    if (!tokens.insert(parts[1]).second) {
      return InvalidArgument(where + "the token of " + parts[0] +
                             " is another user's too: each needs their own");
    }
    users.push_back({parts[0], parts[1]});
  }
  if (users.empty()) return InvalidArgument("the users file " + path + " names no user");
  return users;
}

// --login-token-file: one token, for the user "tablet".
StatusOr<std::vector<User>> ReadLoginTokenFile(const std::string& path,
                                               const std::string& gateway_token) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read the login token file " + path);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    std::istringstream fields(line);
    std::vector<std::string> parts;
    for (std::string f; fields >> f;) parts.push_back(f);
    if (parts.empty() || parts[0][0] == '#') continue;
    const std::string where = path + ":" + std::to_string(number) + ": ";
    if (parts.size() != 1) {
      return InvalidArgument(
          where +
          "expected one token (a \"scope token\" line is the server's --auth-tokens "
          "form: the login token must not be one of the server's tokens)");
    }
    if (const std::string problem = TokenProblem(parts[0], gateway_token); !problem.empty()) {
      return InvalidArgument(where + problem);
    }
    return std::vector<User>{{"tablet", parts[0]}};
  }
  return InvalidArgument("the login token file " + path + " holds no token");
}

// Per client address: failed logins and until when the next is refused. The first
// kFreeFailures cost nothing; then each doubles the wait, from 1 s up to kMaxBackoff.
class LoginBackoff {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr int kFreeFailures = 3;
  static constexpr std::chrono::seconds kMaxBackoff{60};
  static constexpr std::chrono::minutes kForget{15};
  static constexpr size_t kMaxAddresses = 4096;

  // How long `address` must still wait; zero when it may try.
  std::chrono::milliseconds Wait(const std::string& address, Clock::time_point now) const {
    const auto it = entries_.find(address);
    if (it == entries_.end() || it->second.until <= now) return std::chrono::milliseconds(0);
    return std::chrono::duration_cast<std::chrono::milliseconds>(it->second.until - now);
  }

  void Failed(const std::string& address, Clock::time_point now) {
    if (entries_.size() >= kMaxAddresses) Prune(now);
    if (entries_.size() >= kMaxAddresses) entries_.erase(entries_.begin());
    Entry& e = entries_[address];
    if (now - e.last > kForget) e.failures = 0;
    e.last = now;
    ++e.failures;
    if (e.failures > kFreeFailures) {
      const int doublings = std::min(e.failures - kFreeFailures - 1, 6);
      e.until = now + std::min<Clock::duration>(std::chrono::seconds(1 << doublings), kMaxBackoff);
    }
  }

  void Succeeded(const std::string& address) { entries_.erase(address); }

 private:
  struct Entry {
    int failures = 0;
    Clock::time_point last;
    Clock::time_point until;
  };
  void Prune(Clock::time_point now) {
    for (auto it = entries_.begin(); it != entries_.end();) {
      it = now - it->second.last > kForget ? entries_.erase(it) : std::next(it);
    }
  }
  std::map<std::string, Entry> entries_;
};

// --audit-log: one JSON line per mutation; stderr when no file is given. Written from gRPC's
// threads, hence the mutex.
class AuditLog {
 public:
  std::string Open(const std::string& path) {
    if (path.empty()) return "";
    file_.open(path, std::ios::app);
    if (!file_) return "cannot open the audit log " + path + " for appending";
    return "";
  }
  void Write(json entry) {
    char when[32];
    const std::time_t now = std::time(nullptr);
    std::tm utc{};
    gmtime_r(&now, &utc);
    std::strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", &utc);
    entry["time"] = when;
    const std::string line = entry.dump(-1, ' ', false, json::error_handler_t::replace);
    std::lock_guard<std::mutex> lock(mutex_);
    if (file_.is_open()) {
      file_ << line << std::endl;
    } else {
      std::cerr << "reacq-tablet: audit: " << line << std::endl;
    }
  }

 private:
  std::mutex mutex_;
  std::ofstream file_;
};

std::string Header(const http::fields& fields, http::field field) {
  const auto it = fields.find(field);
  return it == fields.end() ? "" : std::string(it->value());
}
std::string Header(const http::fields& fields, const char* name) {
  const auto it = fields.find(name);
  return it == fields.end() ? "" : std::string(it->value());
}
std::string Header(const HttpRequest& req, http::field field) { return Header(req.message, field); }
std::string Header(const HttpRequest& req, const char* name) { return Header(req.message, name); }

std::string CookieValue(const http::fields& fields, const std::string& name) {
  const std::string cookies = Header(fields, http::field::cookie);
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

// The value of `name` in the query string "a=1&b=2", or nullopt.
std::optional<std::string> QueryParam(const std::string& query, const std::string& name) {
  size_t pos = 0;
  while (pos <= query.size()) {
    size_t end = query.find('&', pos);
    if (end == std::string::npos) end = query.size();
    const std::string item = query.substr(pos, end - pos);
    if (item.rfind(name + "=", 0) == 0) return item.substr(name.size() + 1);
    pos = end + 1;
  }
  return std::nullopt;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1" || host == "[::1]") return true;
  in_addr v4{};
  return inet_pton(AF_INET, host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
}

// The name part of a Host header: "name:8080" -> "name", "[::1]:8080" -> "[::1]".
std::string HostName(const std::string& host) {
  if (!host.empty() && host[0] == '[') return host.substr(0, host.find(']') + 1);
  return host.substr(0, host.find(':'));
}

bool IsIpLiteral(const std::string& name) {
  in_addr v4{};
  in6_addr v6{};
  if (inet_pton(AF_INET, name.c_str(), &v4) == 1) return true;
  return name.size() > 2 && name.front() == '[' && name.back() == ']' &&
         inet_pton(AF_INET6, name.substr(1, name.size() - 2).c_str(), &v6) == 1;
}

class Gateway {
 public:
  Gateway(const Flags& flags, std::shared_ptr<grpc::Channel> channel, std::vector<User> users)
      : flags_(flags),
        channel_(std::move(channel)),
        stub_(pb::Reacquisition::NewStub(channel_)),
        feed_(stub_.get(), flags.camera_id),
        users_(std::move(users)),
        https_(!flags.https_cert.empty()) {}

  int Run() {
    if (const std::string err = audit_.Open(flags_.audit_log); !err.empty()) return Fail(err);
    HttpServerOptions options;
    options.host = flags_.host;
    options.port = flags_.port;
    options.max_header_bytes = flags_.max_header_bytes;
    options.max_header_count = flags_.max_header_count;
    options.max_body_bytes = flags_.max_body_bytes;
    options.max_connections = flags_.max_connections;
    options.request_timeout_s = flags_.request_timeout_s;
    options.https_cert = flags_.https_cert;
    options.https_key = flags_.https_key;
    options.tls_reload_interval_s = flags_.tls_reload_interval_s;
    options.body_policy = [this](const http::request_header<>& header, HttpResponse* refusal) {
      return BodyLimit(header, refusal);
    };
    const std::string err =
        server_.Listen(options, [this](std::shared_ptr<const HttpRequest> req, HttpReply reply) {
          Handle(*req, std::move(reply));
        });
    if (!err.empty()) return Fail(err);
    feed_.Start();
    std::cout << "reacq-tablet: serving " << (https_ ? "https" : "http") << "://" << flags_.host
              << ":" << server_.port() << "/ (camera \"" << flags_.camera_id << "\", server "
              << flags_.channel.address << ", " << client::DescribeChannel(flags_.channel) << ", "
              << users_.size() << " user(s))" << std::endl;
    server_.Run();
    feed_.Stop();
    return 0;
  }

 private:
  static int Fail(const std::string& message) {
    std::cerr << "reacq-tablet: " << message << "\n";
    return client::kExitFailed;
  }

  // A server call's context: its deadline and the user it is made for (metadata reacq-user,
  // which the server logs with each mutation).
  std::unique_ptr<grpc::ClientContext> Context(const std::string& user,
                                               double timeout_s = 0) const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    const double s = timeout_s > 0 ? timeout_s : flags_.timeout_s;
    ctx->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(s * 1000)));
    if (!user.empty()) ctx->AddMetadata("reacq-user", user);
    return ctx;
  }

  // One asynchronous server call: its context, request and response live until its callback.
  template <class Request, class Response>
  struct Rpc {
    std::unique_ptr<grpc::ClientContext> context;
    Request request;
    Response response;
  };

  // ---- responses -------------------------------------------------------------------------------
  HttpResponse Response(http::status status, const std::string& type, std::string body) const {
    HttpResponse res{status, 11};
    res.set(http::field::content_type, type);
    res.set("X-Content-Type-Options", "nosniff");
    res.set("X-Frame-Options", "DENY");
    res.set("Referrer-Policy", "no-referrer");
    // No 'unsafe-inline': the page's script and style are /app.js and /app.css.
    res.set("Content-Security-Policy",
            "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
            "connect-src 'self'; frame-ancestors 'none'; form-action 'none'; base-uri 'none'");
    if (https_) res.set("Strict-Transport-Security", "max-age=31536000");
    res.body() = std::move(body);
    return res;
  }

  HttpResponse Json(const json& body, http::status status = http::status::ok) const {
    // Invalid UTF-8 (in a header quoted back, say) is replaced rather than thrown on.
    HttpResponse res = Response(status, "application/json",
                                body.dump(-1, ' ', false, json::error_handler_t::replace));
    res.set(http::field::cache_control, "no-store");
    return res;
  }

  HttpResponse Error(int http_status, const std::string& code, const std::string& message,
                     const std::string& hint) const {
    return Json(json{{"error", {{"code", code}, {"message", message}, {"hint", hint}}}},
                static_cast<http::status>(http_status));
  }

  HttpResponse GrpcError(const grpc::Status& s) const {
    return Error(HttpStatus(s.error_code()), client::StatusCodeName(s.error_code()),
                 s.error_message(), Hint(s.error_code(), s.error_message()));
  }

  // ---- sessions and cross-site protection ------------------------------------------------------
  struct Session {
    std::string csrf;
    std::string user;
    std::chrono::steady_clock::time_point last_used;
  };
  static constexpr size_t kMaxSessions = 64;
  static constexpr std::chrono::hours kSessionIdle{12};
  static constexpr const char* kCookie = "reacq_session";

  // The request's session, or nullptr when it has none (expired, unknown, absent). Sessions are
  // touched on the HTTP server's one thread only.
  const Session* FindSession(const http::fields& req) {
    const std::string id = CookieValue(req, kCookie);
    if (id.empty()) return nullptr;
    const auto now = std::chrono::steady_clock::now();
    for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
      if (!ConstantTimeEquals(id, it->first)) continue;
      if (now - it->second.last_used > kSessionIdle) {
        sessions_.erase(it);
        return nullptr;
      }
      it->second.last_used = now;
      return &it->second;
    }
    return nullptr;
  }

  // Host is an IP address, localhost or an --allowed-host: a page reached by another name is
  // one a DNS rebinding pointed here, and is refused whatever it asks.
  std::optional<HttpResponse> HostRefused(const http::fields& req) const {
    const std::string host = Lower(Header(req, http::field::host));
    if (host.empty()) return Error(400, "INVALID_ARGUMENT", "no Host header", "");
    const std::string name = HostName(host);
    if (IsIpLiteral(name) || name == "localhost") return std::nullopt;
    for (const std::string& allowed : flags_.allowed_hosts) {
      if (allowed == host || allowed == name) return std::nullopt;
    }
    return Error(421, "PERMISSION_DENIED", "the host name " + name + " is not served here",
                 "Open the page by an address the gateway knows, or start reacq-tablet with "
                 "--allowed-host " +
                     name + ".");
  }

  // A mutation: an Origin that is this gateway's (scheme://Host) or an --allowed-origin, and
  // not reported cross-site by the browser.
  std::optional<HttpResponse> OriginRefused(const HttpRequest& req) const {
    if (Header(req, "Sec-Fetch-Site") == "cross-site") {
      return Error(403, "PERMISSION_DENIED", "cross-site request refused", "");
    }
    const std::string origin = Lower(Header(req, http::field::origin));
    if (origin.empty()) {
      return Error(403, "PERMISSION_DENIED", "a request that changes something needs an Origin",
                   "Use the page, or send Origin: " + std::string(https_ ? "https://" : "http://") +
                       "HOST:PORT.");
    }
    bool allowed = origin == std::string(https_ ? "https://" : "http://") +
                                 Lower(Header(req, http::field::host));
    for (const std::string& o : flags_.allowed_origins) allowed = allowed || origin == Lower(o);
    if (!allowed) {
      return Error(403, "PERMISSION_DENIED", "request from another origin (" + origin + ") refused",
                   "Open the page from this gateway, or start it with --allowed-origin.");
    }
    return std::nullopt;
  }

  std::optional<HttpResponse> NotJson(const HttpRequest& req) const {
    std::string type = Header(req, http::field::content_type);
    type = type.substr(0, type.find(';'));
    while (!type.empty() && type.back() == ' ') type.pop_back();
    if (Lower(type) != "application/json") {
      return Error(415, "INVALID_ARGUMENT", "the body must be Content-Type: application/json", "");
    }
    return std::nullopt;
  }

  HttpResponse NeedLogin() const {
    return Error(401, "UNAUTHENTICATED", "log in first (POST /api/login with the token)",
                 "Type your login token for this tablet gateway.");
  }

  std::optional<json> ParseBody(const HttpRequest& req, HttpResponse* error) const {
    try {
      json body = json::parse(req.message.body());
      if (!body.is_object()) throw std::runtime_error("not a JSON object");
      return body;
    } catch (const std::exception& e) {
      *error = Error(400, "INVALID_ARGUMENT", std::string("malformed JSON body: ") + e.what(), "");
      return std::nullopt;
    }
  }

  // The most a request's body may hold, decided from its header before the body is read: a
  // login's is small, and any other body needs a session, so that a client that has not logged
  // in can make the gateway hold at most kLoginBodyBytes per connection.
  static constexpr size_t kLoginBodyBytes = 4096;
  size_t BodyLimit(const http::request_header<>& header, HttpResponse* refusal) {
    if (auto refused = HostRefused(header)) {
      *refusal = std::move(*refused);
      return 0;
    }
    const std::string target(header.target());
    if (target.substr(0, target.find('?')) == "/api/login") return kLoginBodyBytes;
    if (FindSession(header) == nullptr) {
      *refusal = NeedLogin();
      return 0;
    }
    return flags_.max_body_bytes;
  }

  // ---- routing ---------------------------------------------------------------------------------
  void Handle(const HttpRequest& req, const HttpReply& reply) {
    if (auto refused = HostRefused(req.message)) return reply(std::move(*refused));
    const std::string target(req.message.target());
    const std::string path = target.substr(0, target.find('?'));
    const std::string query =
        target.find('?') == std::string::npos ? "" : target.substr(target.find('?') + 1);
    const http::verb method = req.message.method();
    const bool get = method == http::verb::get;
    static const std::regex kFrameJpeg(R"(/api/frame/(\d{1,19})\.jpg)");
    static const std::regex kObject(R"(/api/objects/(\d{1,18}))");
    static const std::regex kRename(R"(/api/objects/(\d{1,18})/rename)");
    std::smatch m;

    if (get && (path == "/" || path == "/index.html")) {
      HttpResponse res = Response(http::status::ok, "text/html; charset=utf-8", kPageHtml);
      res.set(http::field::cache_control, "no-store");
      return reply(std::move(res));
    }
    if (get && path == "/app.js") {
      HttpResponse res = Response(http::status::ok, "text/javascript; charset=utf-8", kPageJs);
      res.set(http::field::cache_control, "no-store");
      return reply(std::move(res));
    }
    if (get && path == "/app.css") {
      HttpResponse res = Response(http::status::ok, "text/css; charset=utf-8", kPageCss);
      res.set(http::field::cache_control, "no-store");
      return reply(std::move(res));
    }
    if (method == http::verb::post && path == "/api/login") return Login(req, reply);

    // Everything else needs a session; mutations need the same origin, JSON and the CSRF token.
    const bool mutation = method == http::verb::post || method == http::verb::delete_;
    if (!get && !mutation) {
      return reply(Error(405, "INVALID_ARGUMENT", "method not allowed", ""));
    }
    if (mutation) {
      if (auto refused = OriginRefused(req)) return reply(std::move(*refused));
      if (method == http::verb::post && path != "/api/logout") {
        if (auto refused = NotJson(req)) return reply(std::move(*refused));
      }
    }
    const Session* session = FindSession(req.message);
    if (session == nullptr) return reply(NeedLogin());
    if (mutation && !ConstantTimeEquals(Header(req, "X-CSRF-Token"), session->csrf)) {
      return reply(
          Error(403, "PERMISSION_DENIED", "missing or wrong X-CSRF-Token", "Reload the page."));
    }
    const std::string user = session->user;

    if (get && path == "/api/status") return Status(reply);
    if (get && path == "/api/frame") return Frame(query, reply);
    if (get && std::regex_match(path, m, kFrameJpeg)) {
      const auto jpeg = feed_.Jpeg(std::stoull(m[1].str()));
      if (!jpeg) {
        return reply(Error(404, "NOT_FOUND", "frame " + m[1].str() + " is no longer kept", ""));
      }
      HttpResponse res = Response(http::status::ok, "image/jpeg", *jpeg);
      res.set(http::field::cache_control, "max-age=60");
      return reply(std::move(res));
    }
    if (get && path == "/api/objects") return ListObjects(user, reply);
    if (method == http::verb::post && path == "/api/logout") {
      sessions_.erase(CookieValue(req.message, kCookie));
      HttpResponse res = Json(json{{"logged_out", true}});
      res.set(http::field::set_cookie, std::string(kCookie) + "=; Path=/; Max-Age=0");
      return reply(std::move(res));
    }
    if (method == http::verb::post && path == "/api/teach") {
      HttpResponse error;
      const auto body = ParseBody(req, &error);
      if (!body) return reply(std::move(error));
      return Teach(*body, user, req.remote_address, reply);
    }
    if (method == http::verb::post && std::regex_match(path, m, kRename)) {
      HttpResponse error;
      const auto body = ParseBody(req, &error);
      if (!body) return reply(std::move(error));
      const json name = body->value("name", json());
      return Rename(std::stoll(m[1].str()), name.is_string() ? name.get<std::string>() : "", user,
                    req.remote_address, reply);
    }
    if (method == http::verb::delete_ && std::regex_match(path, m, kObject)) {
      return Delete(std::stoll(m[1].str()), user, req.remote_address, reply);
    }
    reply(Error(404, "NOT_FOUND", "no such page: " + path.substr(0, 200), ""));
  }

  // ---- handlers --------------------------------------------------------------------------------
  void Login(const HttpRequest& req, const HttpReply& reply) {
    if (auto refused = OriginRefused(req)) return reply(std::move(*refused));
    if (auto refused = NotJson(req)) return reply(std::move(*refused));
    const auto now = std::chrono::steady_clock::now();
    const auto wait = backoff_.Wait(req.remote_address, now);
    if (wait.count() > 0) {
      const auto seconds = (wait.count() + 999) / 1000;
      HttpResponse res = Error(429, "RESOURCE_EXHAUSTED",
                               "too many wrong login tokens from " + req.remote_address +
                                   ": try again in " + std::to_string(seconds) + " s",
                               "Wait, then type the token again.");
      res.set(http::field::retry_after, std::to_string(seconds));
      return reply(std::move(res));
    }
    HttpResponse error;
    const auto body = ParseBody(req, &error);
    if (!body) return reply(std::move(error));
    const json token = body->value("token", json());
    const User* user = nullptr;
    if (token.is_string()) {
      for (const User& u : users_) {
        // Every user is compared, so the time does not tell which (or whether one) matched.
        if (ConstantTimeEquals(token.get<std::string>(), u.token) && user == nullptr) user = &u;
      }
    }
    if (user == nullptr) {
      backoff_.Failed(req.remote_address, now);
      std::cerr << "reacq-tablet: login refused from " << req.remote_address << "\n";
      return reply(
          Error(401, "UNAUTHENTICATED", "wrong login token",
                "Type your token (of reacq-tablet's --users-file or --login-token-file)."));
    }
    backoff_.Succeeded(req.remote_address);
    const std::string id = RandomHex(32);
    Session session{RandomHex(32), user->name, now};
    while (sessions_.size() >= kMaxSessions) {
      auto oldest = sessions_.begin();
      for (auto it = sessions_.begin(); it != sessions_.end(); ++it) {
        if (it->second.last_used < oldest->second.last_used) oldest = it;
      }
      sessions_.erase(oldest);
    }
    sessions_[id] = session;
    std::cerr << "reacq-tablet: " << user->name << " logged in from " << req.remote_address << "\n";
    HttpResponse res = Json(json{{"csrf", session.csrf}, {"user", user->name}});
    res.set(http::field::set_cookie, std::string(kCookie) + "=" + id +
                                         "; Path=/; HttpOnly; SameSite=Strict" +
                                         (https_ ? "; Secure" : ""));
    reply(std::move(res));
  }

  void Status(const HttpReply& reply) {
    auto rpc = std::make_shared<Rpc<pb::GetServerInfoRequest, pb::ServerInfo>>();
    rpc->context = Context("", 3);
    stub_->async()->GetServerInfo(
        rpc->context.get(), &rpc->request, &rpc->response, [this, rpc, reply](grpc::Status s) {
          json out = {{"server", flags_.channel.address},
                      {"camera_id", flags_.camera_id},
                      {"feed", feed_.State()}};
          if (s.ok()) {
            const pb::ServerInfo& info = rpc->response;
            out["server_info"] = {{"version", info.version()},
                                  {"api", info.api()},
                                  {"num_objects", info.num_objects()},
                                  {"store", info.store()}};
            out["server_reachable"] = true;
          } else {
            out["server_reachable"] = false;
            out["server_error"] = client::StatusCodeName(s.error_code()) + ": " + s.error_message();
          }
          reply(Json(out));
        });
  }

  // The long poll: answered at once when a newer frame is there, else when one arrives or the
  // wait ends, whichever comes first; a timer waits, no thread does.
  void Frame(const std::string& query, const HttpReply& reply) {
    uint64_t after = 0;
    int wait_ms = 0;
    try {
      if (const auto v = QueryParam(query, "after")) after = std::stoull(*v);
      if (const auto v = QueryParam(query, "wait_ms")) wait_ms = std::stoi(*v);
    } catch (const std::exception&) {
      return reply(Error(400, "INVALID_ARGUMENT", "after and wait_ms must be integers", ""));
    }
    wait_ms = std::clamp(wait_ms, 0, 10000);
    auto answer = [this, after, reply] {
      const auto snap = feed_.Newer(after);
      reply(Json(json{{"frame", snap ? snap->meta : json(nullptr)}, {"feed", feed_.State()}}));
    };
    if (wait_ms == 0) return answer();
    auto timer = std::make_shared<boost::asio::steady_timer>(server_.io_context(),
                                                             std::chrono::milliseconds(wait_ms));
    std::weak_ptr<boost::asio::steady_timer> weak = timer;
    auto& ioc = server_.io_context();
    const bool waiting = feed_.WakeOnNewer(after, timer, [weak, &ioc] {
      boost::asio::post(ioc, [weak] {
        if (auto t = weak.lock()) t->cancel();
      });
    });
    if (!waiting) return answer();
    timer->async_wait([timer, answer](boost::system::error_code) { answer(); });
  }

  void ListObjects(const std::string& user, const HttpReply& reply) {
    auto rpc = std::make_shared<Rpc<pb::ListObjectsRequest, pb::ListObjectsResponse>>();
    rpc->context = Context(user);
    stub_->async()->ListObjects(rpc->context.get(), &rpc->request, &rpc->response,
                                [this, rpc, reply](grpc::Status s) {
                                  if (!s.ok()) return reply(GrpcError(s));
                                  json objects = json::array();
                                  for (const auto& o : rpc->response.objects()) {
                                    objects.push_back(client::ObjectJson(o));
                                  }
                                  reply(Json(json{{"objects", objects}}));
                                });
  }

  // The object as the audit log names it.
  static json AuditObject(const pb::ObjectInfo& o) {
    return json{{"id", o.id()}, {"name", o.name()}};
  }

  // One audit line for a mutation, whatever its outcome.
  void Audit(const std::string& action, const std::string& user, const std::string& address,
             const json& object, const grpc::Status& s) {
    audit_.Write(json{{"action", action},
                      {"user", user},
                      {"client", address},
                      {"object", object},
                      {"result", client::StatusCodeName(s.error_code())}});
  }

  void Rename(int64_t id, const std::string& name, const std::string& user,
              const std::string& address, const HttpReply& reply) {
    auto rpc = std::make_shared<Rpc<pb::RenameObjectRequest, pb::ObjectInfo>>();
    rpc->context = Context(user);
    rpc->request.set_id(id);
    rpc->request.set_new_name(name);
    stub_->async()->RenameObject(
        rpc->context.get(), &rpc->request, &rpc->response,
        [this, rpc, reply, user, address, id, name](grpc::Status s) {
          Audit("rename", user, address,
                s.ok() ? AuditObject(rpc->response) : json{{"id", id}, {"new_name", name}}, s);
          if (!s.ok()) return reply(GrpcError(s));
          reply(Json(json{{"object", client::ObjectJson(rpc->response)}}));
        });
  }

  void Delete(int64_t id, const std::string& user, const std::string& address,
              const HttpReply& reply) {
    auto rpc = std::make_shared<Rpc<pb::DeleteObjectRequest, pb::DeleteObjectResponse>>();
    rpc->context = Context(user);
    rpc->request.set_id(id);
    stub_->async()->DeleteObject(
        rpc->context.get(), &rpc->request, &rpc->response,
        [this, rpc, reply, user, address, id](grpc::Status s) {
          Audit("delete", user, address,
                s.ok() ? AuditObject(rpc->response.object()) : json{{"id", id}}, s);
          if (!s.ok()) return reply(GrpcError(s));
          reply(Json(json{{"deleted", client::ObjectJson(rpc->response.object())}}));
        });
  }

  void Teach(const json& body, const std::string& user, const std::string& address,
             const HttpReply& reply) {
    auto rpc = std::make_shared<Rpc<pb::TeachRequest, pb::TeachResponse>>();
    pb::TeachRequest& request = rpc->request;
    std::string name = body.value("name", json("")).is_string() ? body.value("name", "") : "";
    const auto b = name.find_first_not_of(" \t\r\n");
    const auto e = name.find_last_not_of(" \t\r\n");
    name = b == std::string::npos ? "" : name.substr(b, e - b + 1);
    if (name.empty()) {
      return reply(Error(400, "INVALID_ARGUMENT", "the object has no name",
                         "Type (or say) a name for the object."));
    }
    if (!body.contains("polygon") || !body["polygon"].is_array() || body["polygon"].size() < 3) {
      return reply(Error(400, "INVALID_ARGUMENT", "the lasso has fewer than 3 points",
                         "Draw a loop around the object on the image."));
    }
    if (!body.contains("frame_id") || !body["frame_id"].is_number_unsigned()) {
      return reply(Error(400, "INVALID_ARGUMENT", "no frame_id: which frame was on screen?",
                         "Wait for the camera image, then draw on it."));
    }
    request.set_name(name);
    const json add_view = body.value("add_view_to_existing", json(false));
    request.set_add_view_to_existing(add_view.is_boolean() && add_view.get<bool>());
    try {
      for (const auto& p : body["polygon"]) {
        auto* point = request.mutable_gesture()->add_points();
        point->set_x(p.at(0).get<double>());
        point->set_y(p.at(1).get<double>());
      }
    } catch (const std::exception&) {
      return reply(Error(400, "INVALID_ARGUMENT", "polygon must be [[x, y], ...] numbers", ""));
    }
    const uint64_t frame_id = body["frame_id"].get<uint64_t>();
    request.mutable_frame_ref()->set_camera_id(flags_.camera_id);
    request.mutable_frame_ref()->set_frame_id(frame_id);
    rpc->context = Context(user);
    auto done = [this, rpc, reply, user, address, name, frame_id](grpc::Status s, bool sent_copy) {
      Audit("teach", user, address,
            s.ok() ? AuditObject(rpc->response.object()) : json{{"name", name}}, s);
      if (!s.ok()) return reply(GrpcError(s));
      reply(Json(json{{"object", client::ObjectJson(rpc->response.object())},
                      {"view_id", rpc->response.view_id()},
                      {"num_keypoints", rpc->response.num_keypoints()},
                      {"frame_id", frame_id},
                      {"sent_frame_copy", sent_copy}}));
    };
    stub_->async()->Teach(
        rpc->context.get(), &rpc->request, &rpc->response,
        [this, rpc, user, frame_id, done](grpc::Status s) {
          if (s.error_code() == grpc::StatusCode::NOT_FOUND &&
              s.error_message().find("frame") != std::string::npos) {
            // The server no longer holds that frame: teach on the gateway's copy of it (the same
            // pixels as displayed, re-encoded by the server for the Watch stream).
            if (const auto jpeg = feed_.Jpeg(frame_id)) {
              pb::Frame* frame = rpc->request.mutable_frame();
              frame->set_camera_id(flags_.camera_id);
              frame->mutable_image()->set_encoded(*jpeg);
              // A context serves one call: the retry gets its own (the first is done with).
              auto retry = std::make_shared<std::unique_ptr<grpc::ClientContext>>(Context(user));
              stub_->async()->Teach(retry->get(), &rpc->request, &rpc->response,
                                    [retry, done](grpc::Status s2) { done(s2, true); });
              return;
            }
          }
          done(s, false);
        });
  }

  const Flags& flags_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Reacquisition::Stub> stub_;
  FrameFeed feed_;
  const std::vector<User> users_;
  const bool https_;
  HttpServer server_;
  AuditLog audit_;
  LoginBackoff backoff_;
  std::map<std::string, Session> sessions_;  // on the HTTP server's thread only
};

// Without --users-file or --login-token-file: a random token in a new file only this user can
// read, whose path (not the token) is printed; removed on exit.
class RandomLoginToken {
 public:
  std::string Make(std::vector<User>* users) {
    const char* dir = std::getenv("XDG_RUNTIME_DIR");
    std::string pattern =
        std::string(dir != nullptr && dir[0] != '\0' ? dir : "/tmp") + "/reacq-tablet-login.XXXXXX";
    const int fd = mkstemp(pattern.data());  // mode 0600
    if (fd < 0) return "cannot create a login token file like " + pattern;
    path_ = pattern;
    const std::string token = RandomHex(16);
    const std::string line = token + "\n";
    const bool ok = write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
    close(fd);
    if (!ok) return "cannot write the login token file " + path_;
    users->push_back({"tablet", token});
    return "";
  }
  const std::string& path() const { return path_; }
  ~RandomLoginToken() {
    if (!path_.empty()) std::remove(path_.c_str());
  }

 private:
  std::string path_;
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
  const auto gateway_token = reacq::client::ResolveToken(flags.channel);
  if (!gateway_token.ok()) {
    std::cerr << "reacq-tablet: " << gateway_token.status().message() << "\n";
    return reacq::client::kExitFailed;
  }
  std::vector<reacq::tablet::User> users;
  reacq::tablet::RandomLoginToken random_token;
  if (!flags.users_file.empty() || !flags.login_token_file.empty()) {
    auto read = !flags.users_file.empty()
                    ? reacq::tablet::ReadUsersFile(flags.users_file, *gateway_token)
                    : reacq::tablet::ReadLoginTokenFile(flags.login_token_file, *gateway_token);
    if (!read.ok()) {
      std::cerr << "reacq-tablet: " << read.status().message() << "\n";
      return reacq::client::kExitFailed;
    }
    users = std::move(*read);
  } else {
    if (const std::string err = random_token.Make(&users); !err.empty()) {
      std::cerr << "reacq-tablet: " << err << "\n";
      return reacq::client::kExitFailed;
    }
    std::cout << "reacq-tablet: login token (user \"tablet\") in " << random_token.path()
              << " (mode 0600, removed on exit): type it on the tablet once" << std::endl;
  }
  auto channel = reacq::client::MakeChannel(flags.channel);
  if (!channel.ok()) {
    std::cerr << "reacq-tablet: " << channel.status().message() << "\n";
    return reacq::client::kExitFailed;
  }
  return reacq::tablet::Gateway(flags, *channel, std::move(users)).Run();
}
