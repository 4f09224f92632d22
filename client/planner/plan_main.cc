// reacq-plan: the language-grounding planner. Parses an English command ("pick up the tire
// pallet"), grounds its referring expression against the objects the server knows, asks the
// server where the object was last seen, and prints a structured plan (or one JSON object per
// command with --json). With --wait, waits until the object is seen again.
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/common/channel.h"
#include "client/planner/grounding.h"
#include "client/planner/language.h"
#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::planner {
namespace {

using nlohmann::json;
namespace pb = ::reacq::v1;

constexpr int kExitOk = 0;
constexpr int kExitError = 1;      // usage, server unreachable, server error
constexpr int kExitNotParsed = 2;  // no action or no object in the command
constexpr int kExitAmbiguous = 3;
constexpr int kExitUnknown = 4;
constexpr int kExitNotSeen = 5;  // --wait elapsed without a sighting

void PrintUsage(std::ostream& out) {
  out << R"(Usage: reacq-plan [options] [COMMAND...]
Grounds an English command against the objects a reacq-server knows and prints a plan: the
action, the object (id, name, where and when it was last seen, approximate world pose) and the
other candidates with their grounding scores. Without COMMAND, reads commands from standard
input, one per line ("it" then refers to the object of the previous command).

Options:
  --server ADDR      the server (default 127.0.0.1:50051)
  --json             one JSON object per command, with status (ok|ambiguous|unknown|error),
                     action, object, candidates, plan
  --wait SECONDS     after grounding, wait up to SECONDS until the object is seen again (a new
                     detection on a Watch stream, or a newer last sighting on any camera)
  --camera ID        a camera to watch while waiting (repeatable; default: the camera that saw
                     the object last, else "default")
  --timeout SECONDS  deadline of each server call (default 10)
  --min-score S      grounding score below which an expression is unknown (default 0.6)
)" << client::ChannelFlagsHelp()
      << R"(  -h, --help         this help

Commands understood (X, Y: names of taught objects, in any word order, plural or with typos):
)";
  for (const std::string& p : SupportedPhrasings()) out << "  " << p << "\n";
  out << R"(
Examples:
  reacq-plan "pick up the tire pallet"
  reacq-plan --json "put it on the truck"
  reacq-plan --wait 30 "go to the generator"
  printf 'pick up the pallet of tires\nput it on the truck\n' | reacq-plan --json

Exit status: 0 ok; 1 error (usage, server); 2 command not understood; 3 ambiguous; 4 unknown
object; 5 not seen within --wait. With several commands, the status of the last failure.
)";
}

struct Flags {
  client::ChannelOptions channel;  // --server, TLS, token
  bool json = false;
  double wait_s = 0.0;
  std::vector<std::string> cameras;
  double timeout_s = 10.0;
  double min_score = 0.6;
  std::vector<std::string> command_words;
};

bool ParseDouble(const std::string& s, double* out) {
  try {
    size_t used = 0;
    *out = std::stod(s, &used);
    return used == s.size() && std::isfinite(*out);
  } catch (...) {
    return false;
  }
}

// Returns "" or an error message.
std::string ParseFlags(int argc, char** argv, Flags* flags, bool* help) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](const char* name) -> std::optional<std::string> {
      if (i + 1 >= argc) return std::nullopt;
      (void)name;
      return std::string(argv[++i]);
    };
    if (arg == "-h" || arg == "--help") {
      *help = true;
      return "";
    } else if (arg == "--json") {
      flags->json = true;
    } else if (client::IsChannelFlag(arg)) {
      const auto v = value(arg.c_str());
      if (!v) return arg + " needs a value";
      client::ApplyChannelFlag(arg, *v, &flags->channel);
    } else if (arg == "--wait" || arg == "--camera" || arg == "--timeout" || arg == "--min-score") {
      const auto v = value(arg.c_str());
      if (!v) return arg + " needs a value";
      double d = 0;
      if (arg == "--camera") {
        flags->cameras.push_back(*v);
      } else if (!ParseDouble(*v, &d)) {
        return arg + " needs a number, got \"" + *v + "\"";
      } else if (arg == "--wait") {
        if (d < 0) return "--wait must be >= 0 seconds, got " + *v;
        flags->wait_s = d;
      } else if (arg == "--timeout") {
        if (d <= 0) return "--timeout must be > 0 seconds, got " + *v;
        flags->timeout_s = d;
      } else {
        flags->min_score = d;
      }
    } else if (arg == "--") {
      for (++i; i < argc; ++i) flags->command_words.push_back(argv[i]);
    } else if (arg.size() > 1 && arg[0] == '-') {
      return "unknown option " + arg + " (see --help)";
    } else {
      flags->command_words.push_back(arg);
    }
  }
  GroundingOptions options;
  options.min_score = flags->min_score;
  const std::string err = options.Check();
  if (!err.empty()) return "--min-score: " + err;
  return "";
}

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string IsoTime(int64_t ns) {
  const std::time_t s = static_cast<std::time_t>(ns / 1000000000);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[64];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%S", &tm);
  std::ostringstream out;
  out << buf << "." << std::setw(3) << std::setfill('0') << (ns % 1000000000) / 1000000 << "Z";
  return out.str();
}

json PolygonJson(const pb::Polygon& polygon) {
  json points = json::array();
  for (const auto& p : polygon.points()) points.push_back({p.x(), p.y()});
  return points;
}

std::pair<double, double> Centroid(const pb::Polygon& polygon) {
  double x = 0, y = 0;
  for (const auto& p : polygon.points()) {
    x += p.x();
    y += p.y();
  }
  const double n = std::max(1, polygon.points_size());
  return {x / n, y / n};
}

json PoseJson(const pb::Pose& p) {
  return {{"x_m", p.x_m()},
          {"y_m", p.y_m()},
          {"z_m", p.z_m()},
          {"roll_rad", p.roll_rad()},
          {"pitch_rad", p.pitch_rad()},
          {"yaw_rad", p.yaw_rad()}};
}

json ObjectJson(const pb::ObjectInfo& info) {
  json o = {{"id", info.id()},
            {"name", info.name()},
            {"num_views", info.num_views()},
            {"created", IsoTime(info.created_ns())}};
  if (info.has_last_seen()) {
    const pb::LastSeen& seen = info.last_seen();
    const auto [cx, cy] = Centroid(seen.polygon());
    o["last_seen"] = {{"time_ns", seen.timestamp_ns()},
                      {"time", IsoTime(seen.timestamp_ns())},
                      {"age_s", (NowNs() - seen.timestamp_ns()) * 1e-9},
                      {"camera_id", seen.camera_id()},
                      {"confidence", seen.confidence()},
                      {"view_id", seen.view_id()},
                      {"polygon", PolygonJson(seen.polygon())},
                      {"centroid", {cx, cy}}};
    if (seen.has_robot_pose()) o["last_seen"]["robot_pose"] = PoseJson(seen.robot_pose());
  } else {
    o["last_seen"] = nullptr;
  }
  if (info.has_world()) {
    const pb::WorldEstimate& w = info.world();
    o["world"] = {
        {"x_m", w.x_m()}, {"y_m", w.y_m()}, {"z_m", w.z_m()}, {"heading_rad", w.heading_rad()}};
  } else {
    o["world"] = nullptr;
  }
  return o;
}

json CandidatesJson(const std::vector<Candidate>& candidates) {
  json out = json::array();
  for (const Candidate& c : candidates) {
    out.push_back({{"id", c.id}, {"name", c.name}, {"score", std::round(c.score * 1000) / 1000}});
  }
  return out;
}

std::string GrpcError(const grpc::Status& status, const std::string& server) {
  std::ostringstream out;
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE ||
      status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    out << "cannot reach reacq-server at " << server << " (" << status.error_message() << ")";
  } else {
    out << "server error " << status.error_code() << ": " << status.error_message();
  }
  return out.str();
}

std::string OrList(const std::vector<Candidate>& candidates) {
  std::string s;
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (i > 0) s += i + 1 == candidates.size() ? " or " : ", ";
    s += "the " + candidates[i].name;
  }
  return s;
}

class Planner {
 public:
  Planner(const Flags& flags, std::shared_ptr<grpc::Channel> channel)
      : flags_(flags), channel_(std::move(channel)), stub_(pb::Reacquisition::NewStub(channel_)) {}

  // Runs one command; prints its result; returns its exit code.
  int Run(const std::string& command) {
    json out = {{"command", command}};
    const int code = Plan(command, &out);
    if (flags_.json) {
      std::cout << out.dump() << std::endl;
    } else {
      PrintHuman(out);
    }
    return code;
  }

 private:
  std::unique_ptr<grpc::ClientContext> Context() const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(flags_.timeout_s * 1000)));
    return ctx;
  }

  int Fail(json* out, const std::string& status, const std::string& message, int code) const {
    (*out)["status"] = status;
    (*out)["message"] = message;
    if (!out->contains("object")) (*out)["object"] = nullptr;
    if (!out->contains("candidates")) (*out)["candidates"] = json::array();
    return code;
  }

  // Grounds `expression` (or resolves a pronoun); fills object/candidates. Returns the object id
  // (0 when not grounded) and sets *status_out / *message_out.
  int64_t GroundExpression(const std::string& expression, bool is_pronoun,
                           const std::vector<NamedObject>& objects, std::string* status_out,
                           std::string* message_out, std::vector<Candidate>* candidates_out) {
    if (is_pronoun) {
      for (const NamedObject& o : objects) {
        if (o.id == last_object_id_) {
          *status_out = "ok";
          candidates_out->push_back({o.id, o.name, 1.0});
          return o.id;
        }
      }
      *status_out = "unknown";
      *message_out = "\"" + expression + "\" refers to no object yet: name the object";
      return 0;
    }
    GroundingOptions options;
    options.min_score = flags_.min_score;
    GroundingResult r = Ground(expression, objects, options);
    if (r.status == GroundingStatus::kAmbiguous && !flags_.json && isatty(STDIN_FILENO)) {
      // Ask for a choice: a number or a name among the candidates.
      std::cerr << "\"" << expression << "\" is ambiguous. Which do you mean?\n";
      for (size_t i = 0; i < r.candidates.size(); ++i) {
        std::cerr << "  [" << i + 1 << "] " << r.candidates[i].name << "\n";
      }
      std::cerr << "choice (number or name, empty to skip): " << std::flush;
      std::string answer;
      if (std::getline(std::cin, answer) && !answer.empty()) {
        std::vector<NamedObject> among;
        for (const Candidate& c : r.candidates) among.push_back({c.id, c.name});
        double index = 0;
        if (ParseDouble(answer, &index) && index >= 1 && index <= among.size()) {
          const Candidate chosen = r.candidates[static_cast<size_t>(index) - 1];
          r.status = GroundingStatus::kOk;
          r.object = chosen;
        } else {
          const GroundingResult again = Ground(answer, among, options);
          if (again.status == GroundingStatus::kOk) r = again;
        }
      }
    }
    *candidates_out = r.candidates;
    *status_out = GroundingStatusName(r.status);
    if (r.status == GroundingStatus::kAmbiguous) {
      *message_out =
          "\"" + expression + "\" is ambiguous: do you mean " + OrList(r.candidates) + "?";
    } else if (r.status == GroundingStatus::kUnknown) {
      if (objects.empty()) {
        *message_out = "no object is known to the server yet: teach \"" + expression + "\" first";
      } else if (r.candidates.empty()) {
        *message_out = "no known object matches \"" + expression + "\"";
      } else {
        *message_out =
            "no known object matches \"" + expression + "\"; closest: " + OrList(r.candidates);
      }
    }
    return r.status == GroundingStatus::kOk ? r.object.id : 0;
  }

  int Plan(const std::string& command, json* out) {
    const auto parsed = ParseCommand(command);
    if (!parsed.ok()) {
      (*out)["action"] = nullptr;
      return Fail(out, "error", parsed.status().message(), kExitNotParsed);
    }
    const ParsedCommand& cmd = *parsed;
    (*out)["action"] = ActionName(cmd.action);
    (*out)["verb"] = cmd.verb;
    (*out)["expression"] = cmd.target();

    pb::ListObjectsResponse list;
    {
      auto ctx = Context();
      const grpc::Status s = stub_->ListObjects(ctx.get(), pb::ListObjectsRequest(), &list);
      if (!s.ok()) return Fail(out, "error", GrpcError(s, flags_.channel.address), kExitError);
    }
    std::vector<NamedObject> objects;
    for (const auto& o : list.objects()) objects.push_back({o.id(), o.name()});

    // put: the thing put ("it", or named) is reported as `carried`; the destination is the object.
    std::optional<int64_t> carried_id;
    if (cmd.action == Action::kPut) {
      std::string status, message;
      std::vector<Candidate> candidates;
      const int64_t id = GroundExpression(cmd.object, cmd.object_is_pronoun, objects, &status,
                                          &message, &candidates);
      json carried = {{"expression", cmd.object}, {"status", status}};
      if (id != 0) {
        carried["id"] = id;
        carried["name"] = candidates.front().name;
        carried_id = id;
      } else if (!message.empty()) {
        carried["message"] = message;
      }
      (*out)["carried"] = carried;
    }

    std::string status, message;
    std::vector<Candidate> candidates;
    const bool target_pronoun = cmd.action != Action::kPut && cmd.object_is_pronoun;
    const int64_t id =
        GroundExpression(cmd.target(), target_pronoun, objects, &status, &message, &candidates);
    (*out)["candidates"] = CandidatesJson(candidates);
    if (id == 0) {
      return Fail(out, status, message, status == "ambiguous" ? kExitAmbiguous : kExitUnknown);
    }

    pb::ObjectInfo info;
    {
      pb::GetObjectRequest request;
      request.set_id(id);
      auto ctx = Context();
      const grpc::Status s = stub_->GetObject(ctx.get(), request, &info);
      if (!s.ok()) return Fail(out, "error", GrpcError(s, flags_.channel.address), kExitError);
    }
    (*out)["status"] = "ok";
    (*out)["object"] = ObjectJson(info);

    if (cmd.action == Action::kBring && !cmd.destination.empty()) {
      std::string dstatus, dmessage;
      std::vector<Candidate> dcandidates;
      const int64_t did =
          GroundExpression(cmd.destination, false, objects, &dstatus, &dmessage, &dcandidates);
      json dest = {{"expression", cmd.destination},
                   {"status", dstatus},
                   {"candidates", CandidatesJson(dcandidates)}};
      if (did != 0) {
        pb::GetObjectRequest request;
        request.set_id(did);
        pb::ObjectInfo dinfo;
        auto ctx = Context();
        if (stub_->GetObject(ctx.get(), request, &dinfo).ok()) dest["object"] = ObjectJson(dinfo);
      } else {
        dest["message"] = dmessage;
      }
      (*out)["destination"] = dest;
    }

    int code = kExitOk;
    if (flags_.wait_s > 0) code = Wait(info, out);
    (*out)["plan"] = Steps(cmd, *out);
    if (cmd.action == Action::kPut) {
      last_object_id_ = carried_id.value_or(0);
    } else {
      last_object_id_ = id;
    }
    return code;
  }

  // The plan as steps a robot executive can follow.
  static json Steps(const ParsedCommand& cmd, const json& out) {
    const json& object = out["object"];
    const std::string name = object["name"];
    json steps = json::array();
    json go = {{"step", "go_to"}, {"object", name}};
    if (!object["world"].is_null()) {
      go["world"] = object["world"];
    } else if (!object["last_seen"].is_null()) {
      go["camera_id"] = object["last_seen"]["camera_id"];
    }
    json look = {{"step", "reacquire"}, {"object", name}, {"object_id", object["id"]}};
    switch (cmd.action) {
      case Action::kWhereIs:
        steps.push_back({{"step", "report"}, {"object", name}});
        break;
      case Action::kFind:
        steps.push_back(go);
        steps.push_back(look);
        break;
      case Action::kGoTo:
        steps.push_back(go);
        break;
      case Action::kPickUp:
        steps.push_back(go);
        steps.push_back(look);
        steps.push_back({{"step", "pick_up"}, {"object", name}});
        break;
      case Action::kBring: {
        steps.push_back(go);
        steps.push_back(look);
        steps.push_back({{"step", "pick_up"}, {"object", name}});
        if (out.contains("destination") && out["destination"].contains("object")) {
          const std::string dest = out["destination"]["object"]["name"];
          steps.push_back({{"step", "go_to"}, {"object", dest}});
          steps.push_back({{"step", "put"}, {"object", name}, {"on", dest}});
        } else {
          steps.push_back({{"step", "return_to_speaker"}});
          steps.push_back({{"step", "hand_over"}, {"object", name}});
        }
        break;
      }
      case Action::kPut: {
        steps.push_back(go);
        steps.push_back(look);
        json put = {{"step", "put"}, {"on", name}};
        if (out.contains("carried") && out["carried"].contains("name")) {
          put["object"] = out["carried"]["name"];
        }
        steps.push_back(put);
        break;
      }
    }
    return steps;
  }

  // Waits until the object is seen again: a detection of it on a Watch stream of one of the
  // cameras, or a last sighting newer than the one at the start (any camera).
  int Wait(const pb::ObjectInfo& info, json* out) {
    std::vector<std::string> cameras = flags_.cameras;
    if (cameras.empty()) {
      cameras.push_back(info.has_last_seen() && !info.last_seen().camera_id().empty()
                            ? info.last_seen().camera_id()
                            : "default");
    }
    const int64_t seen_before = info.has_last_seen() ? info.last_seen().timestamp_ns() : 0;
    std::mutex mutex;
    std::condition_variable cv;
    std::optional<json> sighting;
    std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
    std::vector<std::thread> watchers;
    for (const std::string& camera : cameras) {
      contexts.push_back(std::make_unique<grpc::ClientContext>());
      grpc::ClientContext* ctx = contexts.back().get();
      watchers.emplace_back([this, ctx, camera, &mutex, &cv, &sighting, id = info.id()] {
        pb::WatchRequest request;
        request.set_camera_id(camera);
        request.set_omit_image(true);
        auto reader = stub_->Watch(ctx, request);
        pb::WatchResponse response;
        while (reader->Read(&response)) {
          for (const pb::Detection& d : response.result().detections()) {
            if (d.object_id() != id) continue;
            std::lock_guard<std::mutex> lock(mutex);
            if (!sighting) {
              sighting = json{{"camera_id", response.result().camera_id()},
                              {"time_ns", response.result().timestamp_ns()},
                              {"time", IsoTime(response.result().timestamp_ns())},
                              {"frame_id", response.result().frame_id()},
                              {"confidence", d.confidence()},
                              {"polygon", PolygonJson(d.polygon())},
                              {"via", "watch"}};
            }
            cv.notify_all();
          }
        }
        reader->Finish();
      });
    }
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(flags_.wait_s * 1000));
    std::optional<pb::ObjectInfo> latest;
    while (true) {
      {
        std::unique_lock<std::mutex> lock(mutex);
        if (cv.wait_for(lock, std::chrono::milliseconds(250), [&] { return sighting.has_value(); }))
          break;
      }
      if (std::chrono::steady_clock::now() >= deadline) break;
      pb::GetObjectRequest request;
      request.set_id(info.id());
      pb::ObjectInfo now;
      auto ctx = Context();
      if (stub_->GetObject(ctx.get(), request, &now).ok() && now.has_last_seen() &&
          now.last_seen().timestamp_ns() != seen_before) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!sighting) {
          sighting = json{{"camera_id", now.last_seen().camera_id()},
                          {"time_ns", now.last_seen().timestamp_ns()},
                          {"time", IsoTime(now.last_seen().timestamp_ns())},
                          {"confidence", now.last_seen().confidence()},
                          {"polygon", PolygonJson(now.last_seen().polygon())},
                          {"via", "last_seen"}};
        }
        break;
      }
    }
    for (auto& ctx : contexts) ctx->TryCancel();
    for (auto& t : watchers) t.join();
    json wait = {{"seconds", flags_.wait_s}, {"cameras", cameras}};
    wait["seen"] = sighting.has_value();
    wait["sighting"] = sighting ? *sighting : json(nullptr);
    (*out)["wait"] = wait;
    // The object as it is now, with the new sighting.
    pb::GetObjectRequest request;
    request.set_id(info.id());
    pb::ObjectInfo now;
    auto ctx = Context();
    if (stub_->GetObject(ctx.get(), request, &now).ok()) (*out)["object"] = ObjectJson(now);
    if (!sighting) {
      (*out)["message"] = "not seen within " + std::to_string(flags_.wait_s) + " s";
      return kExitNotSeen;
    }
    return kExitOk;
  }

  void PrintHuman(const json& out) const {
    const std::string status = out.value("status", "error");
    if (status == "error") {
      std::cerr << "reacq-plan: " << out.value("message", "") << std::endl;
      return;
    }
    if (status != "ok") {
      std::cout << out["action"].get<std::string>() << ": " << out.value("message", "") << "\n";
      for (const auto& c : out["candidates"]) {
        std::cout << "  candidate " << c["name"].get<std::string>() << " (object " << c["id"]
                  << ", score " << std::fixed << std::setprecision(2) << c["score"].get<double>()
                  << ")\n";
      }
      std::cout << std::flush;
      return;
    }
    const json& o = out["object"];
    std::cout << out["action"].get<std::string>() << " \"" << o["name"].get<std::string>()
              << "\" (object " << o["id"] << ", " << o["num_views"]
              << (o["num_views"].get<int>() == 1 ? " view" : " views");
    if (!out["candidates"].empty()) {
      std::cout << ", grounding score " << std::fixed << std::setprecision(2)
                << out["candidates"][0]["score"].get<double>();
    }
    std::cout << ")\n";
    if (out.contains("carried")) {
      const json& c = out["carried"];
      std::cout << "  carrying: "
                << (c.contains("name")
                        ? c["name"].get<std::string>()
                        : c["expression"].get<std::string>() + " (" + c.value("message", "?") + ")")
                << "\n";
    }
    if (o["last_seen"].is_null()) {
      std::cout << "  never seen since it was taught\n";
    } else {
      const json& s = o["last_seen"];
      std::cout << "  last seen " << s["time"].get<std::string>() << " (" << std::fixed
                << std::setprecision(1) << s["age_s"].get<double>() << " s ago) by camera \""
                << s["camera_id"].get<std::string>() << "\", confidence " << std::setprecision(2)
                << s["confidence"].get<double>() << ", centred at (" << std::setprecision(0)
                << s["centroid"][0].get<double>() << ", " << s["centroid"][1].get<double>()
                << ") px, polygon";
      for (const auto& p : s["polygon"]) {
        std::cout << " (" << p[0].get<double>() << "," << p[1].get<double>() << ")";
      }
      std::cout << "\n";
    }
    if (!o["world"].is_null()) {
      const json& w = o["world"];
      std::cout << "  approximate world position x " << std::setprecision(2)
                << w["x_m"].get<double>() << " m, y " << w["y_m"].get<double>() << " m, z "
                << w["z_m"].get<double>() << " m, heading " << std::setprecision(1)
                << w["heading_rad"].get<double>() * 180.0 / M_PI << " deg\n";
    }
    if (out.contains("destination")) {
      const json& d = out["destination"];
      std::cout << "  to: "
                << (d.contains("object") ? d["object"]["name"].get<std::string>()
                                         : d.value("message", ""))
                << "\n";
    }
    if (out.contains("wait")) {
      const json& w = out["wait"];
      if (w["seen"].get<bool>()) {
        std::cout << "  seen again at " << w["sighting"]["time"].get<std::string>()
                  << " by camera \"" << w["sighting"]["camera_id"].get<std::string>() << "\"\n";
      } else {
        std::cout << "  not seen within " << w["seconds"] << " s\n";
      }
    }
    std::cout << "  plan:";
    for (const auto& step : out["plan"]) {
      std::cout << " " << step["step"].get<std::string>();
      if (step.contains("object")) std::cout << "(" << step["object"].get<std::string>() << ")";
      if (step.contains("on")) std::cout << " on " << step["on"].get<std::string>();
      std::cout << ";";
    }
    std::cout << std::endl;
  }

  const Flags& flags_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Reacquisition::Stub> stub_;
  int64_t last_object_id_ = 0;  // what "it" refers to
};

int Main(int argc, char** argv) {
  Flags flags;
  bool help = false;
  const std::string err = ParseFlags(argc, argv, &flags, &help);
  if (help) {
    PrintUsage(std::cout);
    return kExitOk;
  }
  if (!err.empty()) {
    std::cerr << "reacq-plan: " << err << "\n";
    return kExitError;
  }
  auto channel = client::MakeChannel(flags.channel);
  if (!channel.ok()) {
    std::cerr << "reacq-plan: " << channel.status().message() << "\n";
    return kExitError;
  }
  Planner planner(flags, *channel);
  if (!flags.command_words.empty()) {
    std::string command;
    for (const std::string& w : flags.command_words) command += (command.empty() ? "" : " ") + w;
    return planner.Run(command);
  }
  if (isatty(STDIN_FILENO))
    std::cerr << "reacq-plan: reading commands, one per line (Ctrl-D ends)\n";
  int code = kExitOk;
  std::string line;
  while (std::getline(std::cin, line)) {
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos || line[b] == '#') continue;
    const int c = planner.Run(line.substr(b));
    if (c != kExitOk) code = c;
  }
  return code;
}

}  // namespace
}  // namespace reacq::planner

int main(int argc, char** argv) { return reacq::planner::Main(argc, argv); }
