#include "client/cli/reacqctl.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <sstream>

#include "client/common/channel.h"
#include "client/common/json.h"
#include "client/common/status.h"
#include "core/camera/camera.h"
#include "core/common/clock.h"
#include "core/common/flags.h"
#include "core/common/numbers.h"
#include "core/viz/annotate.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::cli {
namespace {

using json = nlohmann::json;
using client::DetectResponseJson;
using client::ObjectJson;
using client::ServerInfoJson;

constexpr double kDefaultTimeoutS = 60.0;

// ---- command line ----------------------------------------------------------------------------

struct Globals {
  client::ChannelOptions channel;  // --server, TLS, token
  bool json = false;
  double timeout_s = kDefaultTimeoutS;
};

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The arguments of one command: flags with values, boolean flags, positionals.
struct Args {
  std::vector<std::string> positional;
  std::vector<std::pair<std::string, std::string>> flags;
  std::vector<std::string> switches;

  std::optional<std::string> Get(const std::string& name) const {
    std::optional<std::string> v;
    for (const auto& [n, value] : flags) {
      if (n == name) v = value;
    }
    return v;
  }
  bool Has(const std::string& name) const {
    for (const std::string& s : switches) {
      if (s == name) return true;
    }
    return false;
  }
};

// Splits `args` into globals, the command and its arguments (core/common/flags.h: --flag VALUE
// or --flag=VALUE, anywhere on the line; after "--" everything is positional, e.g. a name
// starting with '-'). std::nullopt to go on, else the exit code (help or a usage error printed).
std::optional<int> ParseArgs(const std::vector<std::string>& args, Globals* globals,
                             std::string* command, Args* rest, std::ostream& out,
                             std::ostream& err) {
  flags::Parser parser("reacqctl", UsageText());
  CLI::App& app = parser.app();
  client::AddChannelFlags(&app, &globals->channel);
  app.add_option("--timeout", globals->timeout_s)->check(flags::NumberAbove(0));
  app.add_flag("--json", globals->json);
  // The commands' own flags: each command checks which it takes.
  static const char* const kValued[] = {"--image",    "--polygon",     "--name",
                                        "--camera",   "--annotate",    "--frame-id",
                                        "--sequence", "--calibration", "--count"};
  static const char* const kSwitches[] = {"--add-view", "--latest", "--no-image"};
  std::map<std::string, std::string> values;
  std::vector<std::pair<std::string, CLI::Option*>> valued, switches;
  for (const char* name : kValued) valued.emplace_back(name, app.add_option(name, values[name]));
  for (const char* name : kSwitches) switches.emplace_back(name, app.add_flag(name));
  std::vector<std::string> positional;
  app.add_option("COMMAND", positional);
  if (const std::optional<int> exit = parser.Parse(args, out, err)) return exit;
  for (const auto& [name, option] : valued) {
    if (option->count() > 0) rest->flags.emplace_back(name, values[name]);
  }
  for (const auto& [name, option] : switches) {
    if (option->count() > 0) rest->switches.push_back(name);
  }
  if (!positional.empty()) {
    *command = positional[0];
    rest->positional.assign(positional.begin() + 1, positional.end());
  }
  return std::nullopt;
}

int64_t ParseId(const std::string& text, const std::string& what) {
  int64_t v = 0;
  if (!ParseInt64(text, &v) || v <= 0) {
    throw UsageError(what + " must be a positive integer, got '" + text + "'");
  }
  return v;
}

bool ReadFile(const std::string& path, std::string* bytes, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = "cannot read " + path + ": " + std::strerror(errno);
    return false;
  }
  std::ostringstream s;
  s << in.rdbuf();
  *bytes = s.str();
  return true;
}

std::string TimeText(int64_t ns) {
  if (ns <= 0) return "unknown";
  return IsoTimeUtc(ns);
}

std::string Fixed(double v, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

std::string PolygonText(const v1::Polygon& polygon) {
  std::string out;
  for (const v1::Point2& p : polygon.points()) {
    if (!out.empty()) out += " ";
    out += Fixed(p.x(), 1) + "," + Fixed(p.y(), 1);
  }
  return out;
}

// ---- talking to the server -------------------------------------------------------------------

class Client {
 public:
  Client(const Globals& globals, std::shared_ptr<grpc::Channel> channel, std::ostream& out,
         std::ostream& err)
      : globals_(globals), out_(out), err_(err), channel_(std::move(channel)) {
    stub_ = v1::Reacquisition::NewStub(channel_);
  }

  std::unique_ptr<grpc::ClientContext> Context(bool deadline = true) const {
    auto context = std::make_unique<grpc::ClientContext>();
    if (deadline) {
      context->set_deadline(
          std::chrono::system_clock::now() +
          std::chrono::milliseconds(static_cast<int64_t>(globals_.timeout_s * 1000.0)));
    }
    return context;
  }

  // Prints the server's message (after `what`, e.g. the file it concerns); returns kExitFailed.
  int Fail(const grpc::Status& status, const std::string& what = "") const {
    return client::PrintError(err_, "reacqctl", status, globals_.channel, what, globals_.timeout_s);
  }

  void Print(const json& j) const { out_ << j.dump() << "\n"; }

  int Teach(const Args& args) {
    const std::optional<std::string> name = args.Get("--name");
    const std::optional<std::string> polygon = args.Get("--polygon");
    const std::optional<std::string> image = args.Get("--image");
    const std::optional<std::string> frame_id = args.Get("--frame-id");
    const std::optional<std::string> sequence = args.Get("--sequence");
    const bool latest = args.Has("--latest");
    if (!name) throw UsageError("teach needs --name NAME");
    if (!polygon) throw UsageError("teach needs --polygon \"x1,y1 x2,y2 x3,y3 ...\"");
    const int sources =
        (image ? 1 : 0) + (frame_id ? 1 : 0) + (sequence ? 1 : 0) + (latest ? 1 : 0);
    if (sources != 1) {
      throw UsageError(
          "teach needs exactly one of --image FILE, --frame-id N, --sequence N or --latest");
    }
    if (!args.positional.empty())
      throw UsageError("teach: unexpected '" + args.positional[0] + "'");
    std::vector<std::pair<double, double>> points;
    std::string error;
    if (!ParsePolygonArg(*polygon, &points, &error)) throw UsageError("--polygon: " + error);

    v1::TeachRequest request;
    request.set_name(*name);
    request.set_add_view_to_existing(args.Has("--add-view"));
    for (const auto& [x, y] : points) {
      v1::Point2* p = request.mutable_gesture()->add_points();
      p->set_x(x);
      p->set_y(y);
    }
    const std::string camera = args.Get("--camera").value_or("");
    if (image) {
      std::string bytes;
      if (!ReadFile(*image, &bytes, &error)) {
        err_ << "reacqctl: " << error << "\n";
        return kExitFailed;
      }
      v1::Frame* frame = request.mutable_frame();
      frame->set_camera_id(camera);
      frame->set_timestamp_ns(WallClockNs());
      frame->mutable_image()->set_encoded(std::move(bytes));
    } else {
      v1::FrameRef* ref = request.mutable_frame_ref();
      ref->set_camera_id(camera);
      if (frame_id) ref->set_frame_id(static_cast<uint64_t>(ParseId(*frame_id, "--frame-id")));
      if (sequence) ref->set_sequence(static_cast<uint64_t>(ParseId(*sequence, "--sequence")));
    }
    v1::TeachResponse response;
    auto context = Context();
    const grpc::Status status = stub_->Teach(context.get(), request, &response);
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      json j = ObjectJson(response.object());
      j["view_id"] = response.view_id();
      j["view_keypoints"] = response.num_keypoints();
      Print(j);
    } else {
      out_ << (request.add_view_to_existing()
                   ? "added view " + std::to_string(response.view_id()) + " to"
                   : std::string("taught"))
           << " '" << response.object().name() << "' (object " << response.object().id()
           << "): " << response.num_keypoints() << " keypoints in view " << response.view_id()
           << ", " << response.object().num_views() << " view(s)\n";
      if (response.object().trackable_only()) {
        out_ << "note: too few keypoints for a model: the object is trackable only (followed while "
                "it stays in view of this camera's stream, not found again after it leaves)\n";
      }
    }
    return kExitOk;
  }

  int Detect(const Args& args) {
    if (args.positional.empty()) throw UsageError("detect needs at least one image FILE");
    const std::string camera = args.Get("--camera").value_or("");
    const std::optional<std::string> annotate = args.Get("--annotate");
    if (annotate) {
      std::error_code ec;
      std::filesystem::create_directories(*annotate, ec);
      if (ec) {
        err_ << "reacqctl: cannot create " << *annotate << ": " << ec.message() << "\n";
        return kExitFailed;
      }
    }
    // One stream for all files, in order, so that views added from one file help the next.
    // Lockstep (the next frame after the previous response): the server drops nothing.
    auto context = Context(/*deadline=*/false);
    std::unique_ptr<grpc::ClientReaderWriter<v1::DetectRequest, v1::DetectResponse>> stream =
        stub_->Detect(context.get());
    int exit_code = kExitOk;
    uint64_t sequence = 0;
    for (const std::string& file : args.positional) {
      std::string bytes, error;
      if (!ReadFile(file, &bytes, &error)) {
        err_ << "reacqctl: " << error << "\n";
        exit_code = kExitFailed;
        continue;
      }
      v1::DetectRequest request;
      v1::Frame* frame = request.mutable_frame();
      frame->set_camera_id(camera);
      frame->set_timestamp_ns(WallClockNs());
      frame->set_sequence(++sequence);
      frame->mutable_image()->set_encoded(bytes);
      v1::DetectResponse response;
      if (!stream->Write(request) || !stream->Read(&response)) {
        const grpc::Status status = stream->Finish();
        return Fail(status.ok() ? grpc::Status(grpc::StatusCode::INTERNAL, "the stream ended early")
                                : status,
                    file);
      }
      std::string annotated;
      if (annotate) annotated = Annotate(file, bytes, response, *annotate);
      if (globals_.json) {
        json j = DetectResponseJson(response);
        j["file"] = file;
        if (!annotated.empty()) j["annotated"] = annotated;
        Print(j);
      } else {
        out_ << DetectLine(file, response)
             << (annotated.empty() ? "" : " [annotated: " + annotated + "]") << "\n";
      }
      out_.flush();
    }
    stream->WritesDone();
    const grpc::Status status = stream->Finish();
    if (!status.ok()) return Fail(status);
    return exit_code;
  }

  // Draws the detections on the image as sent; returns the written path ("" on failure).
  std::string Annotate(const std::string& file, const std::string& bytes,
                       const v1::DetectResponse& response, const std::string& dir) {
    cv::Mat image;
    try {
      image = cv::imdecode(
          cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data())),
          cv::IMREAD_COLOR);
    } catch (const cv::Exception&) {
    }
    if (image.empty()) {
      err_ << "reacqctl: cannot annotate " << file << ": not decodable here\n";
      return "";
    }
    cv::Mat canvas = ToBgr(image);
    for (const v1::Detection& d : response.detections()) {
      Polygon polygon;
      for (const v1::Point2& p : d.polygon().points()) polygon.emplace_back(p.x(), p.y());
      DrawLabelledPolygon(&canvas, polygon, d.name() + " " + Fixed(d.confidence(), 2),
                          ColorForId(d.object_id()));
    }
    const std::string path =
        (std::filesystem::path(dir) / (std::filesystem::path(file).stem().string() + ".png"))
            .string();
    try {
      if (cv::imwrite(path, canvas)) return path;
    } catch (const cv::Exception&) {
    }
    err_ << "reacqctl: cannot write " << path << "\n";
    return "";
  }

  int List(const Args& args) {
    if (!args.positional.empty()) throw UsageError("list takes no arguments");
    v1::ListObjectsResponse response;
    auto context = Context();
    const grpc::Status status = stub_->ListObjects(context.get(), {}, &response);
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      json list = json::array();
      for (const v1::ObjectInfo& o : response.objects()) list.push_back(ObjectJson(o));
      Print(list);
      return kExitOk;
    }
    if (response.objects().empty()) {
      out_ << "no objects\n";
      return kExitOk;
    }
    out_ << std::left << std::setw(6) << "ID" << std::setw(24) << "NAME" << std::setw(7) << "VIEWS"
         << std::setw(10) << "KEYPOINTS"
         << "LAST SEEN\n";
    for (const v1::ObjectInfo& o : response.objects()) {
      out_ << std::left << std::setw(6) << o.id() << std::setw(24) << o.name() << std::setw(7)
           << o.num_views() << std::setw(10) << o.num_keypoints()
           << (o.has_last_seen() ? TimeText(o.last_seen().timestamp_ns()) + " camera '" +
                                       o.last_seen().camera_id() + "' confidence " +
                                       Fixed(o.last_seen().confidence(), 2)
                                 : std::string("never"))
           << "\n";
    }
    return kExitOk;
  }

  int PrintObject(const grpc::Status& status, const v1::ObjectInfo& object) {
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      Print(ObjectJson(object));
    } else {
      out_ << ObjectText(object);
    }
    return kExitOk;
  }

  int Get(const Args& args) {
    if (args.positional.size() != 1) throw UsageError("usage: reacqctl get ID");
    v1::GetObjectRequest request;
    request.set_id(ParseId(args.positional[0], "ID"));
    v1::ObjectInfo response;
    auto context = Context();
    return PrintObject(stub_->GetObject(context.get(), request, &response), response);
  }

  int Query(const Args& args) {
    if (args.positional.empty()) throw UsageError("usage: reacqctl query NAME");
    v1::QueryByNameRequest request;
    std::string name;
    for (const std::string& word : args.positional) name += (name.empty() ? "" : " ") + word;
    request.set_name(name);
    v1::ObjectInfo response;
    auto context = Context();
    return PrintObject(stub_->QueryByName(context.get(), request, &response), response);
  }

  int Rename(const Args& args) {
    if (args.positional.size() < 2) throw UsageError("usage: reacqctl rename ID NEWNAME");
    v1::RenameObjectRequest request;
    request.set_id(ParseId(args.positional[0], "ID"));
    std::string name;
    for (size_t i = 1; i < args.positional.size(); ++i) {
      name += (name.empty() ? "" : " ") + args.positional[i];
    }
    request.set_new_name(name);
    v1::ObjectInfo response;
    auto context = Context();
    const grpc::Status status = stub_->RenameObject(context.get(), request, &response);
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      Print(ObjectJson(response));
    } else {
      out_ << "renamed object " << response.id() << " to '" << response.name() << "'\n";
    }
    return kExitOk;
  }

  int Delete(const Args& args) {
    if (args.positional.size() != 1) throw UsageError("usage: reacqctl delete ID");
    v1::DeleteObjectRequest request;
    request.set_id(ParseId(args.positional[0], "ID"));
    v1::DeleteObjectResponse response;
    auto context = Context();
    const grpc::Status status = stub_->DeleteObject(context.get(), request, &response);
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      json j = ObjectJson(response.object());
      j["deleted"] = true;
      Print(j);
    } else {
      out_ << "deleted object " << response.object().id() << " '" << response.object().name()
           << "' (" << response.object().num_views() << " view(s))\n";
    }
    return kExitOk;
  }

  int Info(const Args& args) {
    if (!args.positional.empty()) throw UsageError("info takes no arguments");
    v1::ServerInfo info;
    auto context = Context();
    const grpc::Status status = stub_->GetServerInfo(context.get(), {}, &info);
    if (!status.ok()) return Fail(status);
    if (globals_.json) {
      Print(ServerInfoJson(info));
      return kExitOk;
    }
    const v1::ServerLimits& l = info.limits();
    out_ << "reacq-server " << info.version() << " (" << info.api() << ") at "
         << globals_.channel.address << "\n"
         << "  store:   " << info.store() << "\n"
         << "  objects: " << info.num_objects() << " (" << info.num_views() << " views)\n"
         << "  streams: " << info.active_detect_streams() << " detect, "
         << info.active_watch_streams() << " watch; " << info.frames_processed()
         << " frames processed, " << info.frames_dropped() << " dropped\n"
         << "  started: " << TimeText(info.started_ns()) << "\n"
         << "  limits:  " << l.max_detect_streams() << " detect streams, " << l.max_watch_streams()
         << " watch streams, queue " << l.queue_depth() << " frames, images up to "
         << l.max_image_width() << "x" << l.max_image_height() << ", messages up to "
         << l.max_message_bytes() << " bytes, " << l.workers() << " workers\n"
         << "  engine parameters:\n";
    for (const v1::EngineParameter& p : info.engine_parameters()) {
      out_ << "    " << std::left << std::setw(26) << p.name() << std::setw(12) << p.value()
           << (p.value() != p.default_value() ? "(default " + p.default_value() + ") " : "")
           << p.description() << "\n";
    }
    return kExitOk;
  }

  int RegisterCamera(const Args& args) {
    const std::optional<std::string> file = args.Get("--calibration");
    if (!file) throw UsageError("register-camera needs --calibration FILE");
    StatusOr<CameraCalibration> calibration = LoadCalibrationFile(*file);
    if (!calibration.ok()) {
      err_ << "reacqctl: " << calibration.status().message() << "\n";
      return kExitFailed;
    }
    v1::RegisterCameraRequest request;
    request.set_camera_id(args.Get("--camera").value_or(""));
    v1::CameraCalibration* c = request.mutable_calibration();
    c->set_fx(calibration->fx);
    c->set_fy(calibration->fy);
    c->set_cx(calibration->cx);
    c->set_cy(calibration->cy);
    for (double d : calibration->distortion) c->add_distortion(d);
    v1::RegisterCameraResponse response;
    auto context = Context();
    const grpc::Status status = stub_->RegisterCamera(context.get(), request, &response);
    if (!status.ok()) return Fail(status);
    const std::string camera = request.camera_id().empty() ? "default" : request.camera_id();
    if (globals_.json) {
      Print({{"camera_id", camera}, {"registered", true}});
    } else {
      out_ << "registered calibration of camera '" << camera << "'\n";
    }
    return kExitOk;
  }

  int Watch(const Args& args) {
    int64_t count = 0;  // 0 = until interrupted
    if (std::optional<std::string> c = args.Get("--count")) count = ParseId(*c, "--count");
    v1::WatchRequest request;
    request.set_camera_id(args.Get("--camera").value_or(""));
    request.set_omit_image(args.Has("--no-image"));
    auto context = Context(/*deadline=*/false);
    auto reader = stub_->Watch(context.get(), request);
    v1::WatchResponse response;
    int64_t received = 0;
    while ((count == 0 || received < count) && reader->Read(&response)) {
      ++received;
      const std::string label = "frame " + std::to_string(response.result().frame_id());
      if (globals_.json) {
        json j = DetectResponseJson(response.result());
        j["results_skipped"] = response.results_skipped();
        j["jpeg_bytes"] = response.jpeg().size();
        Print(j);
      } else {
        out_ << DetectLine(label, response.result()) << " (jpeg " << response.jpeg().size()
             << " bytes, " << response.results_skipped() << " skipped)\n";
      }
      out_.flush();
    }
    if (count != 0 && received >= count) {
      context->TryCancel();
      reader->Finish();
      return kExitOk;
    }
    const grpc::Status status = reader->Finish();
    return status.ok() ? kExitOk : Fail(status);
  }

  int Health(const Args& args) {
    if (!args.positional.empty()) throw UsageError("health takes no arguments");
    auto stub = grpc::health::v1::Health::NewStub(channel_);
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(v1::Reacquisition::service_full_name());
    grpc::health::v1::HealthCheckResponse response;
    auto context = Context();
    const grpc::Status status = stub->Check(context.get(), request, &response);
    if (!status.ok()) return Fail(status);
    const std::string state =
        grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
    if (globals_.json) {
      Print({{"status", state}});
    } else {
      out_ << state << "\n";
    }
    return response.status() == grpc::health::v1::HealthCheckResponse::SERVING ? kExitOk
                                                                               : kExitFailed;
  }

 private:
  const Globals& globals_;
  std::ostream& out_;
  std::ostream& err_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Reacquisition::Stub> stub_;
};

}  // namespace

std::string UsageText() {
  return R"(Usage: reacqctl [--server HOST:PORT] [--json] [--timeout S] COMMAND [ARGS]

The command-line client of reacq-server (default server 127.0.0.1:50051).

Commands:
  teach --image FILE --polygon "x1,y1 x2,y2 x3,y3 ..." --name NAME [--camera ID] [--add-view]
        Teach an object from the region inside the polygon (image pixels). --add-view adds the
        gesture as a new view of the existing object NAME. Instead of --image, --frame-id N,
        --sequence N or --latest teach on a frame the server recently processed for --camera.
  detect [--camera ID] [--annotate DIR] FILE...
        Stream the images, in order, on one Detect stream (views the server adds from one image
        help with the next); one line per image. --annotate writes DIR/<name>.png with the
        detections drawn.
  list                      every object: id, name, views, last seen
  get ID                    one object with its views
  query NAME                the object named NAME (exact, then case-insensitive); NOT_FOUND
                            names the closest known names
  rename ID NEWNAME
  delete ID
  info                      server version, store, limits, engine parameters
  register-camera --calibration FILE [--camera ID]
                            register an OpenCV calibration file (camera_matrix,
                            distortion_coefficients) for a camera
  watch [--camera ID] [--count N] [--no-image]
                            print the camera's processed frames as the server publishes them
  health                    grpc.health.v1 check of the Reacquisition service

Options (anywhere on the line):
  --server HOST:PORT        the server (default 127.0.0.1:50051)
  --json                    JSON output: objects have id, name, views (count), ...; detect
                            prints one JSON object per image with detections [{name,
                            confidence, polygon, ...}]; list prints an array
  --timeout S               deadline of each call, seconds (default 60; detect and watch
                            streams have none: they last as long as their input)
)" + client::ChannelFlagsHelp() +
         R"(  -h, --help                this help

)" + client::ExitCodesHelp() + R"(
Examples:
  reacqctl teach --image box.png --polygon "4,4 320,4 320,219 4,219" --name box
  reacqctl detect --annotate out/ box_in_scene.png
  reacqctl --json query box
)";
}

bool ParsePolygonArg(const std::string& text, std::vector<std::pair<double, double>>* points,
                     std::string* error) {
  std::string normalised = text;
  for (char& c : normalised) {
    if (c == ',' || c == ';') c = ' ';
  }
  std::istringstream in(normalised);
  std::vector<double> values;
  std::string token;
  while (in >> token) {
    double v = 0;
    if (!ParseDouble(token, &v)) {
      *error = "'" + token + "' is not a number";
      return false;
    }
    values.push_back(v);
  }
  if (values.size() % 2 != 0) {
    *error = "odd number of coordinates (" + std::to_string(values.size()) +
             "); expected x,y pairs like \"x1,y1 x2,y2 x3,y3\"";
    return false;
  }
  if (values.size() < 6) {
    *error = "a polygon needs at least 3 points, got " + std::to_string(values.size() / 2);
    return false;
  }
  points->clear();
  for (size_t i = 0; i < values.size(); i += 2) points->emplace_back(values[i], values[i + 1]);
  return true;
}

std::string ObjectText(const v1::ObjectInfo& o) {
  std::ostringstream out;
  out << "object " << o.id() << " '" << o.name() << "'\n"
      << "  views:     " << o.num_views() << " (teach view: " << o.num_keypoints()
      << " keypoints" << (o.trackable_only() ? "; trackable only" : "") << ")\n"
      << "  created:   " << TimeText(o.created_ns()) << "\n";
  if (o.has_last_seen()) {
    const v1::LastSeen& s = o.last_seen();
    out << "  last seen: " << TimeText(s.timestamp_ns()) << " on camera '" << s.camera_id()
        << "', confidence " << Fixed(s.confidence(), 3) << ", view " << s.view_id() << ", polygon "
        << PolygonText(s.polygon()) << "\n";
  } else {
    out << "  last seen: never\n";
  }
  if (o.has_world()) {
    const v1::WorldEstimate& w = o.world();
    out << "  world:     x " << Fixed(w.x_m(), 2) << " m, y " << Fixed(w.y_m(), 2) << " m, z "
        << Fixed(w.z_m(), 2) << " m, heading " << Fixed(w.heading_rad(), 3) << " rad\n";
  } else {
    out << "  world:     unknown (no robot pose given)\n";
  }
  for (const v1::ViewInfo& v : o.views()) {
    out << "  view " << v.id() << ": " << (v.from_user() ? "user gesture" : "augmentation") << ", "
        << v.num_keypoints() << " keypoints, scale " << Fixed(v.scale_to_teach(), 2)
        << " to teach, camera '" << v.camera_id() << "', " << TimeText(v.timestamp_ns()) << ", "
        << v.image_width() << "x" << v.image_height() << "\n";
  }
  return out.str();
}

std::string DetectLine(const std::string& label, const v1::DetectResponse& r) {
  std::ostringstream out;
  out << label << ":";
  if (r.detections().empty()) out << " no detections";
  bool first = true;
  for (const v1::Detection& d : r.detections()) {
    out << (first ? " " : "; ") << d.name() << " (id " << d.object_id() << ")"
        << (d.source() == v1::TRACKED ? (d.bridged() ? " tracked (bridged)" : " tracked") : "")
        << " confidence "
        << Fixed(d.confidence(), 3) << " view " << d.view_id() << " polygon "
        << PolygonText(d.polygon());
    first = false;
  }
  for (const v1::ViewAdded& v : r.views_added()) {
    out << "; +view " << v.view_id() << " of '" << v.name() << "' (scale "
        << Fixed(v.scale_to_teach(), 2) << " to teach)";
  }
  out << " [frame " << r.frame_id() << ", " << r.image_width() << "x" << r.image_height();
  if (r.frames_dropped() > 0) out << ", " << r.frames_dropped() << " dropped";
  out << ", " << Fixed(r.processing_ms(), 0) << " ms]";
  return out.str();
}

int Run(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  Globals globals;
  std::string command;
  Args rest;
  try {
    if (const std::optional<int> exit = ParseArgs(args, &globals, &command, &rest, out, err)) {
      return *exit;
    }
    if (command == "help") {
      out << UsageText();
      return kExitOk;
    }
    if (command.empty()) {
      err << "reacqctl: no command given\n\n" << UsageText();
      return kExitUsage;
    }
    StatusOr<std::shared_ptr<grpc::Channel>> channel = client::MakeChannel(globals.channel);
    if (!channel.ok()) {
      err << "reacqctl: " << channel.status().message() << "\n";
      return kExitFailed;
    }
    Client client(globals, *channel, out, err);
    if (command == "teach") return client.Teach(rest);
    if (command == "detect") return client.Detect(rest);
    if (command == "list") return client.List(rest);
    if (command == "get") return client.Get(rest);
    if (command == "query") return client.Query(rest);
    if (command == "rename") return client.Rename(rest);
    if (command == "delete") return client.Delete(rest);
    if (command == "info") return client.Info(rest);
    if (command == "register-camera") return client.RegisterCamera(rest);
    if (command == "watch") return client.Watch(rest);
    if (command == "health") return client.Health(rest);
    throw UsageError("unknown command '" + command + "'");
  } catch (const UsageError& e) {
    err << "reacqctl: " << e.what() << " (reacqctl --help)\n";
    return kExitUsage;
  }
}

}  // namespace reacq::cli
