// reacq-bench --store-fps: Detect throughput with each object store in the path (issue 31).
//
// An in-process reacq-server (augmentation on, as deployed) is taught the sequence's object on
// its first frame, then two Detect streams (two cameras) send the sequence's frames. Every frame
// with a reacquisition writes last-seen, and the receding or approaching object grows views.
// Each store is run with Detect's writes queued and committed off the engine's lock (the
// server's default, core/store/write_behind.h) and, for comparison, committed under the lock
// as before; runs alternate between the two so that a shared machine's load falls on both.
#include "tests/bench/bench_store.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "reacq/v1/reacq.grpc.pb.h"
#include "server/server.h"
#include "server/store/postgres_object_store.h"
#include "server/store/sqlite_object_store.h"
#include "tests/bench/bench_server.h"

namespace reacq::bench {
namespace {

namespace fs = std::filesystem;

const char* kStoreHelp =
    R"(reacq-bench --store-fps: Detect throughput with each object store in the path.

An in-process reacq-server (augmentation on) is taught the object of --sequence on its first
frame; two Detect streams (two cameras) then send its frames 1..--frames, two in flight each.
Stores: none (memory), SQLite (a new file, WAL, synchronous=FULL), SQLite behind a delay of
--delay-ms per write (a database that far away), and with --pg the PostgreSQL database (EMPTY:
it is emptied before each run and at the end), also with the delay. Each store runs with
Detect's writes queued (the server's default) and committed under the engine's lock (before
issue 31), alternating, --repeats times each; the table gives medians.

  --pg URI          also PostgreSQL (default $REACQ_BENCH_PG_URI)
  --sequence NAME   a sequence of DIR/sequences (default otb_car4)
  --frames N        frames per stream (default 120)
  --delay-ms D      the delayed stores' added time per write (default 20)
  --repeats N       runs per store and mode (default 2)
  --json            one JSON object on stdout (the table goes to stderr)
  --data DIR        shared data directory

Exit status: 0 ok (or skipped: the sequence is absent); 1 a run failed; 2 usage error.
)";

struct StoreFlags {
  std::string pg_uri;
  std::string sequence = "otb_car4";
  int frames = 120;
  int delay_ms = 20;
  int repeats = 2;
  bool json = false;
  std::string data_dir = REACQ_DATA_DIR;
};

// Every write of `store` takes `delay_ms` longer: a database across a network.
class DelayedStore final : public ObjectStore {
 public:
  DelayedStore(std::unique_ptr<ObjectStore> store, int delay_ms)
      : store_(std::move(store)), delay_(delay_ms) {}
  StatusOr<std::vector<Object>> LoadAll() override { return store_->LoadAll(); }
  StatusOr<int64_t> NewObjectId(int64_t proposed) override {
    Sleep();
    return store_->NewObjectId(proposed);
  }
  Status InsertObject(const Object& o) override {
    Sleep();
    return store_->InsertObject(o);
  }
  Status InsertView(int64_t id, const View& v) override {
    Sleep();
    return store_->InsertView(id, v);
  }
  Status DeleteView(int64_t id, int64_t view) override {
    Sleep();
    return store_->DeleteView(id, view);
  }
  Status ReplaceView(int64_t id, const View& v, int64_t replaced) override {
    Sleep();
    return store_->ReplaceView(id, v, replaced);
  }
  StatusOr<int64_t> NextObjectId() override { return store_->NextObjectId(); }
  Status DeleteObject(int64_t id) override {
    Sleep();
    return store_->DeleteObject(id);
  }
  Status RenameObject(int64_t id, const std::string& name) override {
    Sleep();
    return store_->RenameObject(id, name);
  }
  Status UpdateLastSeen(int64_t id, const LastSeen& s,
                        const std::optional<WorldEstimate>& w) override {
    Sleep();
    return store_->UpdateLastSeen(id, s, w);
  }
  Status UpdateLastSeenBatch(const std::vector<LastSeenUpdate>& u,
                             std::vector<int64_t>* not_found) override {
    Sleep();
    return store_->UpdateLastSeenBatch(u, not_found);
  }

 private:
  void Sleep() const { std::this_thread::sleep_for(std::chrono::milliseconds(delay_)); }
  std::unique_ptr<ObjectStore> store_;
  const int delay_;
};

struct Sequence {
  std::vector<std::string> jpegs;  // frames 1..N as stored
  std::vector<std::pair<double, double>> gesture;
};

StatusOr<Sequence> LoadSequence(const StoreFlags& flags) {
  const fs::path dir = fs::path(flags.data_dir) / "sequences" / flags.sequence;
  std::ifstream teach(dir / "teach.txt");
  if (!teach) return NotFound("no " + (dir / "teach.txt").string());
  Sequence s;
  int frame = 0;
  teach >> frame;
  double x = 0, y = 0;
  while (teach >> x >> y) s.gesture.emplace_back(x, y);
  if (frame != 1 || s.gesture.size() < 3) {
    return InvalidArgument((dir / "teach.txt").string() + ": expected frame 1 and a polygon");
  }
  std::vector<fs::path> paths;
  for (const auto& e : fs::directory_iterator(dir / "frames")) paths.push_back(e.path());
  std::sort(paths.begin(), paths.end());
  for (size_t i = 0; i < paths.size() && static_cast<int>(i) < flags.frames; ++i) {
    std::ifstream in(paths[i], std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    s.jpegs.push_back(bytes.str());
  }
  if (s.jpegs.empty()) return NotFound("no frames in " + (dir / "frames").string());
  return s;
}

struct Run {
  double fps = 0;
  double processing_ms = 0;  // mean of the server's processing_ms
  double latency_ms = 0;     // mean send -> response, at the client
  double latency_p95_ms = 0;
  int64_t frames = 0;
  int64_t with_detection = 0;
  int64_t views_added = 0;
};

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

StatusOr<Run> RunOnce(const Sequence& seq, ObjectStore* store, bool write_behind) {
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.store_description = "reacq-bench --store-fps";
  options.write_behind = write_behind;
  StatusOr<std::unique_ptr<server::ReacqServer>> srv = server::ReacqServer::Start(options, store);
  if (!srv.ok()) return srv.status();
  auto channel = grpc::CreateChannel((*srv)->address(), grpc::InsecureChannelCredentials());
  auto stub = v1::Reacquisition::NewStub(channel);
  {
    v1::TeachRequest request;
    request.mutable_frame()->set_camera_id("cam-0");
    request.mutable_frame()->mutable_image()->set_encoded(seq.jpegs[0]);
    for (const auto& [x, y] : seq.gesture) {
      v1::Point2* p = request.mutable_gesture()->add_points();
      p->set_x(x);
      p->set_y(y);
    }
    request.set_name("bench object");
    v1::TeachResponse response;
    grpc::ClientContext context;
    const grpc::Status s = stub->Teach(&context, request, &response);
    if (!s.ok()) return Unavailable("Teach: " + s.error_message());
  }
  constexpr int kStreams = 2;
  constexpr int kWindow = 2;
  std::vector<std::vector<double>> finish(kStreams);
  std::vector<std::vector<double>> latency(kStreams);
  std::vector<double> processing(kStreams, 0.0);
  std::vector<int64_t> detected(kStreams, 0), views(kStreams, 0);
  std::vector<std::string> errors(kStreams);
  auto now_ms = [] {
    return std::chrono::duration<double, std::milli>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  };
  std::vector<std::thread> threads;
  for (int k = 0; k < kStreams; ++k) {
    threads.emplace_back([&, k] {
      grpc::ChannelArguments args;
      args.SetMaxReceiveMessageSize(-1);
      args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
      auto ch =
          grpc::CreateCustomChannel((*srv)->address(), grpc::InsecureChannelCredentials(), args);
      auto st = v1::Reacquisition::NewStub(ch);
      grpc::ClientContext context;
      auto stream = st->Detect(&context);
      std::mutex m;
      std::condition_variable cv;
      int in_flight = 0;
      std::vector<double> sent(seq.jpegs.size(), 0.0);
      std::thread writer([&] {
        for (size_t i = 0; i < seq.jpegs.size(); ++i) {
          {
            std::unique_lock<std::mutex> lock(m);
            cv.wait(lock, [&] { return in_flight < kWindow; });
            ++in_flight;
            sent[i] = now_ms();
          }
          v1::DetectRequest request;
          request.mutable_frame()->set_camera_id("cam-" + std::to_string(k));
          request.mutable_frame()->set_sequence(i);
          // 30 fps video, as recorded: the tracks follow frame to frame.
          request.mutable_frame()->set_timestamp_ns(1000000000LL +
                                                    static_cast<int64_t>(i) * 33333333LL);
          request.mutable_frame()->mutable_image()->set_encoded(seq.jpegs[i]);
          if (!stream->Write(request)) break;
        }
        stream->WritesDone();
      });
      v1::DetectResponse r;
      while (stream->Read(&r)) {
        const double t = now_ms();
        finish[k].push_back(t);
        if (r.sequence() < sent.size()) latency[k].push_back(t - sent[r.sequence()]);
        processing[k] += r.processing_ms();
        detected[k] += r.detections_size() > 0 ? 1 : 0;
        views[k] += r.views_added_size();
        {
          std::lock_guard<std::mutex> lock(m);
          --in_flight;
        }
        cv.notify_all();
      }
      writer.join();
      const grpc::Status s = stream->Finish();
      if (!s.ok()) errors[k] = s.error_message();
    });
  }
  for (std::thread& t : threads) t.join();
  (*srv)->Shutdown();
  srv->reset();
  for (const std::string& e : errors) {
    if (!e.empty()) return Unavailable("Detect: " + e);
  }
  Run run;
  std::vector<double> all_latency;
  for (int k = 0; k < kStreams; ++k) {
    run.frames += static_cast<int64_t>(finish[k].size());
    run.processing_ms += processing[k];
    run.with_detection += detected[k];
    run.views_added += views[k];
    all_latency.insert(all_latency.end(), latency[k].begin(), latency[k].end());
  }
  if (run.frames > 0) run.processing_ms /= static_cast<double>(run.frames);
  double sum = 0;
  for (double l : all_latency) sum += l;
  run.latency_ms = all_latency.empty() ? 0 : sum / static_cast<double>(all_latency.size());
  run.latency_p95_ms = Percentile(all_latency, 0.95);
  run.fps = FpsFromFinishTimes(finish, /*warmup=*/5);
  return run;
}

Status EmptyStore(ObjectStore* store) {
  StatusOr<std::vector<Object>> all = store->LoadAll();
  if (!all.ok()) return all.status();
  for (const Object& o : *all) {
    Status s = store->DeleteObject(o.id);
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

std::string Fmt(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

}  // namespace

bool WantsStoreFps(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--store-fps") return true;
  }
  return false;
}

int StoreFpsMain(int argc, char** argv) {
  StoreFlags flags;
  if (const char* pg = std::getenv("REACQ_BENCH_PG_URI")) flags.pg_uri = pg;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "reacq-bench --store-fps: " << a << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    auto int_value = [&](int lo) {
      const std::string v = value();
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || n < lo || n > 100000) {
        std::cerr << "reacq-bench --store-fps: " << a << " " << v
                  << ": expected an integer >= " << lo << "\n";
        std::exit(2);
      }
      return static_cast<int>(n);
    };
    if (a == "--store-fps") continue;
    if (a == "--help" || a == "-h") {
      std::cout << kStoreHelp;
      return 0;
    }
    if (a == "--pg") {
      flags.pg_uri = value();
    } else if (a == "--sequence") {
      flags.sequence = value();
    } else if (a == "--frames") {
      flags.frames = int_value(10);
    } else if (a == "--delay-ms") {
      flags.delay_ms = int_value(0);
    } else if (a == "--repeats") {
      flags.repeats = int_value(1);
    } else if (a == "--json") {
      flags.json = true;
    } else if (a == "--data") {
      flags.data_dir = value();
    } else {
      std::cerr << "reacq-bench --store-fps: unknown flag " << a << " (see --store-fps --help)\n";
      return 2;
    }
  }
  StatusOr<Sequence> seq = LoadSequence(flags);
  if (!seq.ok()) {
    std::cerr << "reacq-bench: skipped: " << seq.status().ToString() << "\n";
    return 0;
  }
  const fs::path tmp = fs::temp_directory_path() / ("reacq-store-fps." + std::to_string(getpid()));
  fs::create_directories(tmp);
  int file_counter = 0;
  struct Case {
    std::string name;
    std::function<StatusOr<std::unique_ptr<ObjectStore>>()> open;
  };
  auto sqlite = [&]() -> StatusOr<std::unique_ptr<ObjectStore>> {
    const std::string path = (tmp / ("objects-" + std::to_string(++file_counter) + ".db")).string();
    StatusOr<std::unique_ptr<SqliteObjectStore>> s = SqliteObjectStore::Open(path);
    if (!s.ok()) return s.status();
    return std::unique_ptr<ObjectStore>(std::move(*s));
  };
  auto postgres = [&]() -> StatusOr<std::unique_ptr<ObjectStore>> {
    StatusOr<std::unique_ptr<PostgresObjectStore>> s = PostgresObjectStore::Open(flags.pg_uri);
    if (!s.ok()) return s.status();
    Status e = EmptyStore(s->get());
    if (!e.ok()) return e;
    return std::unique_ptr<ObjectStore>(std::move(*s));
  };
  auto delayed = [&](std::function<StatusOr<std::unique_ptr<ObjectStore>>()> open) {
    return [open, &flags]() -> StatusOr<std::unique_ptr<ObjectStore>> {
      StatusOr<std::unique_ptr<ObjectStore>> s = open();
      if (!s.ok()) return s.status();
      return std::unique_ptr<ObjectStore>(
          std::make_unique<DelayedStore>(std::move(*s), flags.delay_ms));
    };
  };
  std::vector<Case> cases = {
      {"none", [] { return StatusOr<std::unique_ptr<ObjectStore>>(nullptr); }},
      {"sqlite", sqlite},
      {"sqlite+" + std::to_string(flags.delay_ms) + "ms", delayed(sqlite)},
  };
  if (!flags.pg_uri.empty()) {
    cases.push_back({"postgresql", postgres});
    cases.push_back({"postgresql+" + std::to_string(flags.delay_ms) + "ms", delayed(postgres)});
  }
  nlohmann::json out = nlohmann::json::array();
  std::ostringstream table;
  table << "Detect with the store in the path: " << flags.sequence << ", 2 streams x "
        << seq->jpegs.size() << " frames, medians of " << flags.repeats << "\n"
        << "  store                 writes      frames/s  processing ms  latency ms (p95)  "
           "frames with a detection  views added\n";
  int exit_code = 0;
  for (const Case& c : cases) {
    std::vector<double> fps[2], proc[2], lat[2], p95[2];
    int64_t detected[2] = {0, 0}, views[2] = {0, 0};
    for (int r = 0; r < flags.repeats && exit_code == 0; ++r) {
      for (int m = 0; m < 2; ++m) {
        const bool write_behind = (m + r) % 2 == 0;  // alternate which goes first
        StatusOr<std::unique_ptr<ObjectStore>> store = c.open();
        if (!store.ok()) {
          std::cerr << "reacq-bench --store-fps: " << c.name << ": " << store.status().ToString()
                    << "\n";
          exit_code = 1;
          break;
        }
        StatusOr<Run> run = RunOnce(*seq, store->get(), write_behind);
        if (!run.ok()) {
          std::cerr << "reacq-bench --store-fps: " << c.name << ": " << run.status().ToString()
                    << "\n";
          exit_code = 1;
          break;
        }
        const int k = write_behind ? 0 : 1;
        fps[k].push_back(run->fps);
        proc[k].push_back(run->processing_ms);
        lat[k].push_back(run->latency_ms);
        p95[k].push_back(run->latency_p95_ms);
        detected[k] = run->with_detection;
        views[k] = run->views_added;
        std::cerr << "  " << c.name << (write_behind ? " queued" : " under the lock") << ": "
                  << Fmt(run->fps, 2) << " frames/s, " << run->views_added << " views\n";
      }
    }
    if (exit_code != 0) break;
    for (int k = 0; k < 2; ++k) {
      const std::string mode = k == 0 ? "queued" : "under lock";
      table << "  " << c.name << std::string(22 - std::min<size_t>(21, c.name.size()), ' ') << mode
            << std::string(12 - mode.size(), ' ') << Fmt(Median(fps[k]), 2) << "      "
            << Fmt(Median(proc[k]), 1) << "          " << Fmt(Median(lat[k]), 1) << " ("
            << Fmt(Median(p95[k]), 1) << ")         " << detected[k] << "                      "
            << views[k] << "\n";
      out.push_back({{"store", c.name},
                     {"writes", k == 0 ? "queued" : "under_lock"},
                     {"fps", Median(fps[k])},
                     {"processing_ms", Median(proc[k])},
                     {"latency_ms", Median(lat[k])},
                     {"latency_p95_ms", Median(p95[k])},
                     {"frames_with_detection", detected[k]},
                     {"views_added", views[k]}});
    }
  }
  if (!flags.pg_uri.empty() && exit_code == 0) {
    StatusOr<std::unique_ptr<ObjectStore>> store = postgres();  // leaves it empty
    if (!store.ok()) exit_code = 1;
  }
  fs::remove_all(tmp);
  std::cerr << table.str();
  if (flags.json) std::cout << nlohmann::json{{"store_fps", out}}.dump(2) << std::endl;
  return exit_code;
}

}  // namespace reacq::bench
