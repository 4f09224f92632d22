// reacq-tablet: a small web gateway between a tablet browser and a reacq-server. It serves one
// page (embedded in the binary), follows the camera's Watch stream (latest processed frame +
// detections; latest wins) and turns the page's requests into gRPC calls: Teach with a reference
// to the frame that was on screen, ListObjects, RenameObject, DeleteObject.
//
// HTTP API (JSON; errors are {"error": {"code": "ALREADY_EXISTS", "message": ..., "hint": ...}}
// with a matching HTTP status):
//   GET    /                            the page
//   GET    /api/status                  gateway + server state
//   GET    /api/frame?after=V&wait_ms=T the latest frame's metadata and detections, waiting up to
//                                       T ms (<= 10000) for one newer than version V
//   GET    /api/frame/ID.jpg            the JPEG of a recent frame (the gateway keeps a few)
//   POST   /api/teach                   {"frame_id", "polygon": [[x,y],...], "name",
//                                        "add_view_to_existing"}
//   GET    /api/objects                 the objects
//   POST   /api/objects/ID/rename       {"name"}
//   DELETE /api/objects/ID
#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <deque>
#include <iostream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include "client/tablet/page.h"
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
                     printed on start; 0.0.0.0 to serve other machines, e.g. the tablet)
  --camera-id ID     the camera to show and teach on (default "default")
  --timeout S        deadline of each server call, seconds (default 20)
  -h, --help         this help

Then open http://HOST:PORT/ on the tablet.
)";
}

struct Flags {
  std::string server = "127.0.0.1:50051";
  std::string host = "127.0.0.1";
  int port = 8080;
  std::string camera_id = "default";
  double timeout_s = 20;
};

std::string ParseFlags(int argc, char** argv, Flags* f, bool* help) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "-h" || arg == "--help") {
      *help = true;
      return "";
    }
    if (arg != "--server" && arg != "--listen" && arg != "--camera-id" && arg != "--timeout") {
      return "unknown argument " + arg + " (see --help)";
    }
    if (i + 1 >= argc) return arg + " needs a value";
    const std::string v = argv[++i];
    try {
      if (arg == "--server") {
        f->server = v;
      } else if (arg == "--camera-id") {
        if (v.empty()) return "--camera-id must not be empty";
        f->camera_id = v;
      } else if (arg == "--listen") {
        const auto colon = v.rfind(':');
        if (colon == std::string::npos) return "--listen needs HOST:PORT, got \"" + v + "\"";
        f->host = v.substr(0, colon);
        size_t used = 0;
        const std::string port = v.substr(colon + 1);
        f->port = std::stoi(port, &used);
        if (used != port.size() || f->port < 0 || f->port > 65535 || f->host.empty()) {
          return "--listen needs HOST:PORT with a port in 0..65535, got \"" + v + "\"";
        }
      } else {
        size_t used = 0;
        f->timeout_s = std::stod(v, &used);
        if (used != v.size() || !(f->timeout_s > 0)) return "--timeout needs seconds > 0, got " + v;
      }
    } catch (const std::exception&) {
      return arg + ": bad value \"" + v + "\"";
    }
  }
  return "";
}

std::string CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    default:
      return "UNKNOWN";
  }
}

int HttpStatus(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      return 400;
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
  SendError(res, HttpStatus(s.error_code()), CodeName(s.error_code()), s.error_message(),
            Hint(s.error_code(), s.error_message()));
}

void SendJson(httplib::Response& res, const json& body) {
  res.set_header("Cache-Control", "no-store");
  res.set_content(body.dump(), "application/json");
}

json PolygonJson(const pb::Polygon& polygon) {
  json pts = json::array();
  for (const auto& p : polygon.points()) pts.push_back({p.x(), p.y()});
  return pts;
}

json ObjectJson(const pb::ObjectInfo& o) {
  json j = {{"id", o.id()},
            {"name", o.name()},
            {"num_views", o.num_views()},
            {"num_keypoints", o.num_keypoints()},
            {"trackable_only", o.trackable_only()},
            {"created_ns", o.created_ns()}};
  if (o.has_last_seen()) {
    j["last_seen"] = {{"timestamp_ns", o.last_seen().timestamp_ns()},
                      {"camera_id", o.last_seen().camera_id()},
                      {"confidence", o.last_seen().confidence()},
                      {"polygon", PolygonJson(o.last_seen().polygon())}};
  } else {
    j["last_seen"] = nullptr;
  }
  return j;
}

json ResultJson(const pb::DetectResponse& r) {
  json dets = json::array();
  for (const auto& d : r.detections()) {
    dets.push_back({{"object_id", d.object_id()},
                    {"name", d.name()},
                    {"confidence", d.confidence()},
                    {"polygon", PolygonJson(d.polygon())},
                    {"num_inliers", d.num_inliers()},
                    {"source", d.source() == pb::TRACKED ? "tracked" : "reacquired"}});
  }
  json views = json::array();
  for (const auto& v : r.views_added()) {
    views.push_back({{"object_id", v.object_id()}, {"name", v.name()}, {"view_id", v.view_id()}});
  }
  return {{"frame_id", r.frame_id()},
          {"camera_id", r.camera_id()},
          {"sequence", r.sequence()},
          {"timestamp_ns", r.timestamp_ns()},
          {"width", r.image_width()},
          {"height", r.image_height()},
          {"processing_ms", r.processing_ms()},
          {"detections", dets},
          {"views_added", views}};
}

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
        watch_state_ = "watch stream ended: " + CodeName(s.error_code()) + ": " + s.error_message();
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

class Gateway {
 public:
  explicit Gateway(const Flags& flags)
      : flags_(flags),
        channel_(grpc::CreateChannel(flags.server, grpc::InsecureChannelCredentials())),
        stub_(pb::Reacquisition::NewStub(channel_)),
        feed_(stub_.get(), flags.camera_id) {}

  int Run() {
    Routes();
    // SO_REUSEADDR only: httplib's default also sets SO_REUSEPORT, which would let the gateway
    // "bind" a port another server (even reacq-server) is listening on.
    server_.set_socket_options([](socket_t sock) {
      int yes = 1;
      setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, reinterpret_cast<const void*>(&yes), sizeof(yes));
    });
    int port = flags_.port;
    if (port == 0) {
      port = server_.bind_to_any_port(flags_.host);
      if (port <= 0) return Fail("cannot listen on " + flags_.host + ":0");
    } else if (!server_.bind_to_port(flags_.host, port)) {
      return Fail("cannot listen on " + flags_.host + ":" + std::to_string(port) +
                  " (in use? try another --listen port)");
    }
    feed_.Start();
    std::cout << "reacq-tablet: serving http://" << flags_.host << ":" << port << "/ (camera \""
              << flags_.camera_id << "\", server " << flags_.server << ")" << std::endl;
    g_server = &server_;
    std::signal(SIGINT, OnSignal);
    std::signal(SIGTERM, OnSignal);
    const bool ok = server_.listen_after_bind();
    g_server = nullptr;
    feed_.Stop();
    return ok ? 0 : Fail("the HTTP server stopped with an error");
  }

 private:
  static int Fail(const std::string& message) {
    std::cerr << "reacq-tablet: " << message << "\n";
    return 1;
  }

  std::unique_ptr<grpc::ClientContext> Context() const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(flags_.timeout_s * 1000)));
    return ctx;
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
    server_.Get("/", [](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      res.set_content(kPageHtml, "text/html; charset=utf-8");
    });

    server_.Get("/api/status", [this](const httplib::Request&, httplib::Response& res) {
      json out = {
          {"server", flags_.server}, {"camera_id", flags_.camera_id}, {"feed", feed_.State()}};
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
        out["server_error"] = CodeName(s.error_code()) + ": " + s.error_message();
      }
      SendJson(res, out);
    });

    server_.Get("/api/frame", [this](const httplib::Request& req, httplib::Response& res) {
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

    server_.Get(R"(/api/frame/(\d+)\.jpg)",
                [this](const httplib::Request& req, httplib::Response& res) {
                  const auto jpeg = feed_.Jpeg(std::stoull(req.matches[1].str()));
                  if (!jpeg) {
                    SendError(res, 404, "NOT_FOUND",
                              "frame " + req.matches[1].str() + " is no longer kept", "");
                    return;
                  }
                  res.set_header("Cache-Control", "max-age=60");
                  res.set_content(*jpeg, "image/jpeg");
                });

    server_.Post("/api/teach", [this](const httplib::Request& req, httplib::Response& res) {
      const auto body = ParseBody(req, res);
      if (!body) return;
      Teach(*body, res);
    });

    server_.Get("/api/objects", [this](const httplib::Request&, httplib::Response& res) {
      pb::ListObjectsResponse list;
      auto ctx = Context();
      const grpc::Status s = stub_->ListObjects(ctx.get(), pb::ListObjectsRequest(), &list);
      if (!s.ok()) return SendGrpcError(res, s);
      json objects = json::array();
      for (const auto& o : list.objects()) objects.push_back(ObjectJson(o));
      SendJson(res, json{{"objects", objects}});
    });

    server_.Post(R"(/api/objects/(\d+)/rename)",
                 [this](const httplib::Request& req, httplib::Response& res) {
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

    server_.Delete(R"(/api/objects/(\d+))",
                   [this](const httplib::Request& req, httplib::Response& res) {
                     pb::DeleteObjectRequest request;
                     request.set_id(std::stoll(req.matches[1].str()));
                     pb::DeleteObjectResponse response;
                     auto ctx = Context();
                     const grpc::Status s = stub_->DeleteObject(ctx.get(), request, &response);
                     if (!s.ok()) return SendGrpcError(res, s);
                     SendJson(res, json{{"deleted", ObjectJson(response.object())}});
                   });

    server_.set_exception_handler(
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
  httplib::Server server_;
};

}  // namespace
}  // namespace reacq::tablet

int main(int argc, char** argv) {
  reacq::tablet::Flags flags;
  bool help = false;
  const std::string err = reacq::tablet::ParseFlags(argc, argv, &flags, &help);
  if (help) {
    reacq::tablet::PrintUsage(std::cout);
    return 0;
  }
  if (!err.empty()) {
    std::cerr << "reacq-tablet: " << err << "\n";
    return 1;
  }
  return reacq::tablet::Gateway(flags).Run();
}
