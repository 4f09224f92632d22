// reacq-plan: the language-grounding planner. Parses an English command ("go to the generator
// and then pick up the crate next to it"), grounds every noun phrase against the objects the
// server knows (relations against their landmarks, from the objects' world estimates or image
// positions), and prints a plan of steps (or one JSON object per command with --json). With
// --wait, waits until the object of the last step is seen again. With --context FILE, "it" in
// one command refers to the last object grounded by an earlier one.
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/common/channel.h"
#include "client/common/json.h"
#include "client/common/status.h"
#include "client/planner/grounding.h"
#include "client/planner/language.h"
#include "client/planner/plan.h"
#include "core/common/clock.h"
#include "core/common/flags.h"
#include "core/common/numbers.h"
#include "reacq/v1/reacq.grpc.pb.h"

namespace reacq::planner {
namespace {

using nlohmann::json;
namespace pb = ::reacq::v1;

// Exit codes (client/common/status.h): 1 also when not seen within --wait, 2 also for a bad
// --context file; 3: not understood, ambiguous, unknown object, or refused.
using client::kExitFailed;
using client::kExitNotGrounded;
using client::kExitOk;
using client::kExitUsage;
using client::ObjectJson;
using client::PolygonJson;

void PrintUsage(std::ostream& out) {
  out << R"(Usage: reacq-plan [options] [COMMAND...]
Parses an English command into steps, grounds every object it names against the objects a
reacq-server knows, and prints the plan: per step the action, the object (id, name, where and
when it was last seen, approximate world pose), the landmark and relation that picked it out,
and the grounding score. The plan is "ok" only when every step's object is grounded with a clear
margin over the next candidate; otherwise it is "ambiguous" (with the candidates and a question
to ask: "which crate: the engine crate or the red crate?"), "unknown" (an object matches nothing
known), "refused" (a negated command: never acted on) or "not_understood". Without COMMAND,
reads commands from standard input, one per line ("it" then refers to the object of the
previous command).

Options:
  --server ADDR      the server (default 127.0.0.1:50051)
  --json             one JSON object per command: status, message, question, steps[] (action,
                     status, object, destination, landmark, relation, score, candidates[],
                     question), excluded[], refused[]; and, for the step the plan hinges on (the
                     first not grounded, else the last), action, object (the full object, in
                     the form of reacqctl --json get; for put: where it goes), seen (time,
                     age_s and image centroid of its last sighting, or null), candidates,
                     carried, destination; plan (the executive's go_to/reacquire/pick_up/...
                     sequence)
  --context FILE     a small state file: "it" / "that one" in a command with no earlier object
                     is the last object grounded by a previous command; rewritten after every
                     ok plan (a missing file is an empty context)
  --wait SECONDS     after grounding, wait up to SECONDS until the last step's object is seen
                     again (a new detection on a Watch stream, or a newer last sighting)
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
Relations are scored from the objects' world estimates when both have one (the object is taken
2 m along the heading from where the robot stood; left/right/front/behind as seen along the
landmark's heading), else from their last image positions when both were seen by the same
camera; otherwise the candidates are listed and the plan is ambiguous. The landmark is never
the target.

Examples:
  reacq-plan "pick up the tire pallet"
  reacq-plan --json "go to the generator and then pick up the crate next to it"
  reacq-plan --context /tmp/plan.ctx "pick up the engine crate"
  reacq-plan --context /tmp/plan.ctx "put it on the red truck"
  reacq-plan --wait 30 "go to the generator"
  printf 'pick up the pallet of tires\nput it on the truck\n' | reacq-plan --json

Exit status: 0 ok; 1 failed (server unreachable or in error, or not seen within --wait); 2 usage
error (bad option or --context file); 3 not grounded (not understood, ambiguous, unknown object,
or refused). With several commands, the status of the last failure.
)";
}

struct Flags {
  client::ChannelOptions channel;  // --server, TLS, token
  bool json = false;
  double wait_s = 0.0;
  std::vector<std::string> cameras;
  double timeout_s = 10.0;
  double min_score = 0.6;
  std::string context_file;
  std::vector<std::string> command_words;
};

// The flags (core/common/flags.h); std::nullopt to go on, else the exit code.
std::optional<int> ParseFlags(int argc, char** argv, Flags* flags) {
  std::ostringstream usage;
  PrintUsage(usage);
  reacq::flags::Parser parser("reacq-plan", usage.str());
  CLI::App& app = parser.app();
  client::AddChannelFlags(&app, &flags->channel);
  app.add_flag("--json", flags->json);
  app.add_option("--wait", flags->wait_s)->check(reacq::flags::NumberAtLeast(0));
  app.add_option("--camera", flags->cameras)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("--timeout", flags->timeout_s)->check(reacq::flags::NumberAbove(0));
  app.add_option("--min-score", flags->min_score)->check(reacq::flags::AnyNumber());
  app.add_option("--context", flags->context_file)->check(reacq::flags::NonEmpty());
  app.add_option("COMMAND", flags->command_words);
  parser.AddCheck([flags] {
    GroundingOptions options;
    options.min_score = flags->min_score;
    const std::string err = options.Check();
    return err.empty() ? "" : "--min-score: " + err;
  });
  return parser.Parse(argc, argv, std::cout, std::cerr);
}

// The --context file: {"last_object_id": N, "name": "..."}. Missing = no context.
struct ContextFile {
  int64_t object_id = 0;
  std::string name;
};

// Returns "" or an error message.
std::string ReadContext(const std::string& path, ContextFile* out) {
  std::ifstream in(path);
  if (!in.good()) return "";  // not written yet
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().size() > 65536) return "--context " + path + ": larger than 64 KiB";
  if (text.str().find_first_not_of(" \t\r\n") == std::string::npos) return "";
  try {
    const json j = json::parse(text.str());
    if (!j.is_object() || !j.contains("last_object_id") || !j["last_object_id"].is_number_integer())
      return "--context " + path + ": no integer \"last_object_id\"";
    out->object_id = j["last_object_id"].get<int64_t>();
    out->name = j.value("name", "");
  } catch (const std::exception& e) {
    return "--context " + path + ": not JSON (" + e.what() + ")";
  }
  return "";
}

bool WriteContext(const std::string& path, const ContextFile& context) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << json{{"last_object_id", context.object_id}, {"name", context.name}}.dump() << "\n";
    if (!out.good()) return false;
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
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

// What the planner adds to the object it prints (next to it, as "seen", so that "object" has
// the one ObjectInfo form of every client): when and where in the image it was last seen.
json SeenJson(const pb::ObjectInfo& info) {
  if (!info.has_last_seen()) return nullptr;
  const pb::LastSeen& seen = info.last_seen();
  const auto [cx, cy] = Centroid(seen.polygon());
  return {{"time", IsoTimeUtc(seen.timestamp_ns())},
          {"age_s", (WallClockNs() - seen.timestamp_ns()) * 1e-9},
          {"centroid", {cx, cy}}};
}

void SetObject(const pb::ObjectInfo& info, json* out) {
  (*out)["object"] = ObjectJson(info);
  (*out)["seen"] = SeenJson(info);
}

json CandidatesJson(const std::vector<Candidate>& candidates) {
  json out = json::array();
  for (const Candidate& c : candidates) {
    out.push_back({{"id", c.id}, {"name", c.name}, {"score", std::round(c.score * 1000) / 1000}});
  }
  return out;
}

json CandidateRef(const Candidate& c) {
  if (c.id == 0) return nullptr;
  return {{"id", c.id}, {"name", c.name}};
}

// The object as the grounding sees it: world estimate and last image position.
WorldObject ToWorldObject(const pb::ObjectInfo& info) {
  WorldObject o;
  o.id = info.id();
  o.name = info.name();
  if (info.has_world()) {
    const pb::WorldEstimate& w = info.world();
    o.world = WorldPosition{w.x_m(), w.y_m(), w.z_m(), w.heading_rad()};
  }
  if (info.has_last_seen() && info.last_seen().polygon().points_size() >= 3) {
    const pb::Polygon& polygon = info.last_seen().polygon();
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const auto& p : polygon.points()) {
      x0 = std::min(x0, p.x());
      y0 = std::min(y0, p.y());
      x1 = std::max(x1, p.x());
      y1 = std::max(y1, p.y());
    }
    const auto [cx, cy] = Centroid(polygon);
    o.image = ImagePosition{info.last_seen().camera_id(), cx, cy, x1 - x0, y1 - y0};
  }
  return o;
}

class Planner {
 public:
  Planner(const Flags& flags, std::shared_ptr<grpc::Channel> channel)
      : flags_(flags), channel_(std::move(channel)), stub_(pb::Reacquisition::NewStub(channel_)) {}

  // Reads the --context file; "" or an error message.
  std::string LoadContext() {
    if (flags_.context_file.empty()) return "";
    ContextFile context;
    const std::string err = ReadContext(flags_.context_file, &context);
    if (err.empty()) last_object_id_ = context.object_id;
    return err;
  }

  // Runs one command; prints its result; returns its exit code.
  int Run(const std::string& command) {
    json out = {{"command", command}};
    const int code = PlanCommand(command, &out);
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
    if (!out->contains("steps")) (*out)["steps"] = json::array();
    return code;
  }

  // Asks on the terminal which candidate an ambiguous step means; true when answered.
  bool Choose(PlanStep* step) {
    std::cerr << step->question << "\n";
    for (size_t i = 0; i < step->candidates.size(); ++i) {
      std::cerr << "  [" << i + 1 << "] " << step->candidates[i].name << "\n";
    }
    std::cerr << "choice (number or name, empty to skip): " << std::flush;
    std::string answer;
    if (!std::getline(std::cin, answer) || answer.empty()) return false;
    std::optional<Candidate> chosen;
    int64_t index = 0;
    if (ParseInt64(answer, &index) && index >= 1 &&
        static_cast<size_t>(index) <= step->candidates.size()) {
      chosen = step->candidates[static_cast<size_t>(index) - 1];
    } else {
      std::vector<NamedObject> among;
      for (const Candidate& c : step->candidates) among.push_back({c.id, c.name});
      const GroundingResult again = Ground(answer, among);
      if (again.status == GroundingStatus::kOk) chosen = again.object;
    }
    if (!chosen) return false;
    if (step->unresolved == "destination") {
      step->destination = *chosen;
    } else {
      step->object = *chosen;
      step->score = chosen->score;
    }
    step->status = GroundingStatus::kOk;
    step->unresolved.clear();
    step->question.clear();
    step->message.clear();
    return true;
  }

  // The full ObjectInfo of `id` (cached per command).
  const pb::ObjectInfo* Info(int64_t id, std::string* error) {
    auto it = infos_.find(id);
    if (it != infos_.end()) return &it->second;
    pb::GetObjectRequest request;
    request.set_id(id);
    pb::ObjectInfo info;
    auto ctx = Context();
    const grpc::Status s = stub_->GetObject(ctx.get(), request, &info);
    if (!s.ok()) {
      *error = client::DescribeError(s, flags_.channel, flags_.timeout_s);
      return nullptr;
    }
    return &(infos_[id] = info);
  }

  int PlanCommand(const std::string& command, json* out) {
    infos_.clear();
    pb::ListObjectsResponse list;
    {
      auto ctx = Context();
      const grpc::Status s = stub_->ListObjects(ctx.get(), pb::ListObjectsRequest(), &list);
      if (!s.ok()) return Fail(out, "error", client::DescribeError(s, flags_.channel, flags_.timeout_s), kExitFailed);
    }
    std::vector<WorldObject> objects;
    for (const auto& o : list.objects()) objects.push_back(ToWorldObject(o));
    PlanOptions options;
    options.grounding.min_score = flags_.min_score;
    Plan plan = MakePlan(command, objects, last_object_id_, options);

    // On a terminal, ask which candidate each ambiguous step means.
    if (plan.status == "ambiguous" && !flags_.json && isatty(STDIN_FILENO) && !stdin_commands_) {
      bool all = true;
      for (PlanStep& step : plan.steps) {
        if (step.status == GroundingStatus::kOk) continue;
        if (step.status != GroundingStatus::kAmbiguous || step.unresolved == "reading" ||
            !Choose(&step)) {
          all = false;
          break;
        }
      }
      if (all) {
        plan.status = "ok";
        plan.message.clear();
        plan.question.clear();
        const PlanStep& last = plan.steps.back();
        if (last.object.id != 0) plan.last_object_id = last.object.id;
      }
    }

    (*out)["status"] = plan.status;
    (*out)["message"] = plan.message;
    (*out)["question"] = plan.question.empty() ? json(nullptr) : json(plan.question);
    json steps = json::array();
    for (const PlanStep& s : plan.steps) {
      json j = {{"action", ActionName(s.action)},
                {"status", GroundingStatusName(s.status)},
                {"expression", s.expression},
                {"object", CandidateRef(s.object)},
                {"landmark", CandidateRef(s.landmark)},
                {"relation",
                 s.relation == Relation::kNone ? json(nullptr) : json(RelationName(s.relation))},
                {"score", std::round(s.score * 1000) / 1000},
                {"candidates", CandidatesJson(s.candidates)}};
      if (s.has_destination) {
        j["destination"] = CandidateRef(s.destination);
        j["destination_expression"] = s.destination_expression;
      }
      if (s.status != GroundingStatus::kOk) {
        j["unresolved"] = s.unresolved;
        j["message"] = s.message;
        if (!s.question.empty()) j["question"] = s.question;
      }
      steps.push_back(j);
    }
    (*out)["steps"] = steps;
    json excluded = json::array();
    for (const Candidate& c : plan.excluded) excluded.push_back(CandidateRef(c));
    (*out)["excluded"] = excluded;
    (*out)["refused"] = plan.refused;

    if (plan.steps.empty()) {
      (*out)["action"] = nullptr;
      return Fail(out, plan.status, plan.message, kExitNotGrounded);
    }
    // The step the plan hinges on: the first not grounded, else the last.
    size_t main = plan.steps.size() - 1;
    for (size_t i = 0; i < plan.steps.size(); ++i) {
      if (plan.steps[i].status != GroundingStatus::kOk) {
        main = i;
        break;
      }
    }
    const PlanStep& step = plan.steps[main];
    (*out)["action"] = ActionName(step.action);
    (*out)["expression"] =
        step.action == Action::kPut ? step.destination_expression : step.expression;
    (*out)["candidates"] = CandidatesJson(step.candidates);
    if (plan.status != "ok") return Fail(out, plan.status, plan.message, kExitNotGrounded);

    std::string error;
    for (const PlanStep& s : plan.steps) {
      for (int64_t id : {s.object.id, s.destination.id}) {
        if (id != 0 && Info(id, &error) == nullptr) return Fail(out, "error", error, kExitFailed);
      }
    }
    // The old single-command shape: object = what the step is about (for put: where it goes).
    const int64_t target = step.action == Action::kPut ? step.destination.id : step.object.id;
    if (target != 0) SetObject(*Info(target, &error), out);
    if (step.action == Action::kPut) {
      (*out)["carried"] = {{"expression", step.expression},
                           {"status", "ok"},
                           {"id", step.object.id},
                           {"name", step.object.name}};
    } else if (step.has_destination && step.destination.id != 0) {
      (*out)["destination"] = {{"expression", step.destination_expression},
                               {"status", "ok"},
                               {"object", ObjectJson(*Info(step.destination.id, &error))}};
    }
    (*out)["plan"] = Executive(plan);

    int code = kExitOk;
    if (flags_.wait_s > 0 && target != 0) code = Wait(*Info(target, &error), out);
    last_object_id_ = plan.last_object_id;
    if (!flags_.context_file.empty() && plan.last_object_id != 0) {
      const pb::ObjectInfo* last = Info(plan.last_object_id, &error);
      if (!WriteContext(flags_.context_file,
                        {plan.last_object_id, last != nullptr ? last->name() : ""})) {
        std::cerr << "reacq-plan: cannot write --context " << flags_.context_file << "\n";
      }
    }
    return code;
  }

  json GoTo(int64_t id) {
    std::string error;
    const pb::ObjectInfo& info = *Info(id, &error);
    json go = {{"step", "go_to"}, {"object", info.name()}};
    const json o = ObjectJson(info);
    if (!o["world"].is_null()) {
      go["world"] = o["world"];
    } else if (!o["last_seen"].is_null()) {
      go["camera_id"] = o["last_seen"]["camera_id"];
    }
    return go;
  }

  // The plan as steps a robot executive can follow.
  json Executive(const Plan& plan) {
    json steps = json::array();
    for (const PlanStep& s : plan.steps) {
      const std::string name = s.object.name;
      json look = {{"step", "reacquire"}, {"object", name}, {"object_id", s.object.id}};
      switch (s.action) {
        case Action::kStop:
          steps.push_back({{"step", "stop"}});
          break;
        case Action::kWhereIs:
          steps.push_back({{"step", "report"}, {"object", name}});
          break;
        case Action::kFind:
          steps.push_back(GoTo(s.object.id));
          steps.push_back(look);
          break;
        case Action::kGoTo:
          steps.push_back(GoTo(s.object.id));
          break;
        case Action::kPickUp:
          steps.push_back(GoTo(s.object.id));
          steps.push_back(look);
          steps.push_back({{"step", "pick_up"}, {"object", name}});
          break;
        case Action::kBring:
        case Action::kMove:
        case Action::kPut:
          steps.push_back(GoTo(s.object.id));
          steps.push_back(look);
          steps.push_back({{"step", "pick_up"}, {"object", name}});
          if (s.action == Action::kPut && !s.has_destination) {
            steps.push_back({{"step", "put_down"}, {"object", name}});
            break;
          }
          if (s.has_destination && s.destination.id != 0) {
            steps.push_back(GoTo(s.destination.id));
            steps.push_back({{"step", "put"},
                             {"object", name},
                             {"on", s.destination.name},
                             {"relation", s.action == Action::kBring ? "to" : "at"}});
          } else if (s.action == Action::kBring) {
            steps.push_back({{"step", "return_to_speaker"}});
            steps.push_back({{"step", "hand_over"}, {"object", name}});
          } else {
            steps.push_back({{"step", "ask_where"}, {"object", name}});
          }
          break;
        case Action::kTopic:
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
            // A bridged result (its appearance no longer matches the object) is not a sighting.
            if (d.object_id() != id || d.bridged()) continue;
            std::lock_guard<std::mutex> lock(mutex);
            if (!sighting) {
              sighting = json{{"camera_id", response.result().camera_id()},
                              {"time_ns", response.result().timestamp_ns()},
                              {"time", IsoTimeUtc(response.result().timestamp_ns())},
                              {"frame_id", response.result().frame_id()},
                              {"confidence", d.confidence()},
                              {"polygon", PolygonJson(d.polygon())},
                              {"source", d.source() == pb::TRACKED ? "tracked" : "reacquired"},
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
                          {"time", IsoTimeUtc(now.last_seen().timestamp_ns())},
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
    if (stub_->GetObject(ctx.get(), request, &now).ok()) SetObject(now, out);
    if (!sighting) {
      (*out)["message"] = "not seen within " + std::to_string(flags_.wait_s) + " s";
      return kExitFailed;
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
      const std::string message = out.value("message", "");
      std::cout << status << ": " << message << "\n";
      // The question about the part not grounded, when the message does not already ask it
      // ("where should the engine crate go? ..." for an unknown destination).
      if (out["question"].is_string()) {
        const std::string question = out["question"].get<std::string>();
        if (!question.empty() && message.find(question) == std::string::npos) {
          std::cout << "  question: " << question << "\n";
        }
      }
      for (const auto& s : out["steps"]) {
        std::cout << "  step " << s["action"].get<std::string>() << ": "
                  << s["status"].get<std::string>();
        if (!s["object"].is_null()) std::cout << " " << s["object"]["name"].get<std::string>();
        std::cout << "\n";
        if (s["status"] == "ok") continue;
        for (const auto& c : s["candidates"]) {
          std::cout << "    candidate " << c["name"].get<std::string>() << " (object " << c["id"]
                    << ", score " << std::fixed << std::setprecision(2) << c["score"].get<double>()
                    << ")\n";
        }
      }
      std::cout << std::flush;
      return;
    }
    int n = 0;
    for (const auto& s : out["steps"]) {
      std::cout << ++n << ". " << s["action"].get<std::string>();
      if (!s["object"].is_null()) {
        std::cout << " \"" << s["object"]["name"].get<std::string>() << "\" (object "
                  << s["object"]["id"] << ", grounding score " << std::fixed << std::setprecision(2)
                  << s["score"].get<double>();
        if (!s["landmark"].is_null()) {
          std::cout << "; " << s["relation"].get<std::string>() << " the "
                    << s["landmark"]["name"].get<std::string>();
        }
        std::cout << ")";
      }
      if (s.contains("destination") && !s["destination"].is_null()) {
        std::cout << " -> \"" << s["destination"]["name"].get<std::string>() << "\"";
      }
      std::cout << "\n";
    }
    if (out.contains("refused") && !out["refused"].empty()) {
      for (const auto& r : out["refused"]) {
        std::cout << "  not done (negated): " << r.get<std::string>() << "\n";
      }
    }
    const json& o = out["object"];
    if (!o.is_null()) {
      std::cout << "  " << o["name"].get<std::string>() << ": " << o["views"]
                << (o["views"].get<int>() == 1 ? " view" : " views");
      if (o["last_seen"].is_null() || out["seen"].is_null()) {
        std::cout << ", never seen since it was taught\n";
      } else {
        const json& s = o["last_seen"];
        const json& seen = out["seen"];
        std::cout << ", last seen " << seen["time"].get<std::string>() << " (" << std::fixed
                  << std::setprecision(1) << seen["age_s"].get<double>() << " s ago) by camera \""
                  << s["camera_id"].get<std::string>() << "\", confidence " << std::setprecision(2)
                  << s["confidence"].get<double>() << ", centred at (" << std::setprecision(0)
                  << seen["centroid"][0].get<double>() << ", "
                  << seen["centroid"][1].get<double>() << ") px\n";
      }
      if (!o["world"].is_null()) {
        const json& w = o["world"];
        std::cout << "  approximate world position x " << std::setprecision(2)
                  << w["x_m"].get<double>() << " m, y " << w["y_m"].get<double>() << " m, z "
                  << w["z_m"].get<double>() << " m, heading " << std::setprecision(1)
                  << w["heading_rad"].get<double>() * 180.0 / M_PI << " deg\n";
      }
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

 public:
  bool stdin_commands_ = false;  // commands come from standard input: do not ask on it

 private:
  const Flags& flags_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::Reacquisition::Stub> stub_;
  std::map<int64_t, pb::ObjectInfo> infos_;
  int64_t last_object_id_ = 0;  // what "it" refers to
};

int Main(int argc, char** argv) {
  Flags flags;
  if (const std::optional<int> exit = ParseFlags(argc, argv, &flags)) return *exit;
  auto channel = client::MakeChannel(flags.channel);
  if (!channel.ok()) {
    std::cerr << "reacq-plan: " << channel.status().message() << "\n";
    return kExitFailed;
  }
  Planner planner(flags, *channel);
  const std::string context_err = planner.LoadContext();
  if (!context_err.empty()) {
    std::cerr << "reacq-plan: " << context_err << "\n";
    return kExitUsage;
  }
  if (!flags.command_words.empty()) {
    std::string command;
    for (const std::string& w : flags.command_words) command += (command.empty() ? "" : " ") + w;
    return planner.Run(command);
  }
  planner.stdin_commands_ = true;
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
