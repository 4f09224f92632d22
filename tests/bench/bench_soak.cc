// reacq-bench --soak MINUTES (issue 12, sustained load): a real reacq-server process on
// loopback over a 100-object SQLite database, `--soak-streams` (8) Detect streams each sending
// JPEG frames at a fixed rate (`--soak-hz`, 2 Hz) for MINUTES, one connection per stream. It
// reports per minute the frames sent, answered and dropped, p50/p99 latency (send -> response)
// and the server's RSS (/proc/PID/status VmRSS, sampled every second), and fails (exit 1) when
// - a frame is unaccounted for: on every stream, frames sent == responses + the server's
//   frames_dropped_total in the last response, no sequence answered twice or never sent, and
//   every stream ended OK;
// - RSS after the reference time leaves +-10% of its value at the reference time. MINUTES
//   count from the end of a warm-up (every stream has had 10 frames answered: the server's
//   frame cache, 8 frames per camera, is full and tracks have started; at most 180 s, else it
//   fails); the reference is minute 1 after it (or a third of the run when it is shorter than 3
//   minutes, so that the 1-minute ctest checks its last 40 s against second 20);
// - the server exits with anything but 0 after SIGTERM.
#include "tests/bench/bench_soak.h"

#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/common/flags.h"
#include "core/engine/options.h"
#include "reacq/v1/reacq.grpc.pb.h"
#include "tests/bench/bench_data.h"
#include "tests/bench/bench_server.h"

extern char** environ;

namespace reacq::bench {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void Say(const std::string& message) {
  std::cerr << "reacq-bench --soak: " << message << std::endl;
}

const char* kSoakHelp =
    R"(reacq-bench --soak MINUTES: sustained load through a real reacq-server process.

Builds a database of --soak-objects objects (1 view each, real frames, see README.md) into a
SQLite file, starts reacq-server on it (127.0.0.1, a free port), and runs --soak-streams Detect
streams sending JPEG frames at --soak-hz each for MINUTES (fractions allowed). Prints a table
per minute: frames sent / answered / dropped, p50 / p99 latency, server RSS. MINUTES start after
a warm-up (every stream has had 10 frames answered, at most 180 s). Exits 1 when a frame is
unaccounted for, when RSS after the reference time (minute 1 after the warm-up, or a third of a
shorter run) leaves +-10% of its value then, or when the server does not exit cleanly.

  --soak-streams N     concurrent Detect streams (default 8)
  --soak-hz F          frames per second per stream (default 2)
  --soak-objects N     objects in the database (default 100)
  --soak-size WxH      size of the frames sent (default 640x480, a robot camera's; the
                       database's views come from 1296x964 frames)
  --soak-rss-tolerance F  allowed relative RSS change after the reference (default 0.10)
  --server PATH        the reacq-server binary (default: next to reacq-bench's build, see --help)
  --data DIR           shared data directory

Exit status: 0 ok (or skipped: the shared data is absent); 1 a check failed (see above); 2 usage
error (malformed command line).
)";

struct SoakFlags {
  double minutes = 1.0;
  int streams = 8;
  double hz = 2.0;
  int objects = 100;
  double rss_tolerance = 0.10;
  int width = 640, height = 480;  // of the frames sent
  std::string server_bin;
  std::string data_dir = REACQ_DATA_DIR;
};

// A sent frame and what became of it.
struct FrameRecord {
  double sent_s = 0;       // since the start of the streams
  double latency_ms = -1;  // < 0: not answered
  bool error = false;      // answered with an error_code (the server's fault for this frame)
};

struct StreamResult {
  std::vector<FrameRecord> frames;  // by sequence
  int64_t responses = 0;
  int64_t duplicate_or_unknown = 0;  // responses for a sequence never sent or already answered
  uint64_t dropped_total = 0;        // frames_dropped_total of the last response
  uint64_t dropped_sum = 0;          // sum of frames_dropped over the responses
  std::string status;                // "" = OK
  std::atomic<int64_t> answered{0};  // for the warm-up monitor
};

// Until the warm-up ends, end_s is infinite; then warm-up end + the soak's duration.
struct Schedule {
  std::atomic<double> end_s{std::numeric_limits<double>::infinity()};
};

int64_t ReadVmRssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atoll(line.c_str() + 6);
  }
  return -1;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t i = static_cast<size_t>(std::ceil(p * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

std::string Fmt(double v, int decimals = 0) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", decimals, v);
  return b;
}

// The reacq-server binary: --server, else $REACQ_SERVER_BIN, else the build's (compile-time)
// path, else reacq-server next to this program.
std::string FindServer(const std::string& flag) {
  if (!flag.empty()) return flag;
  if (const char* env = std::getenv("REACQ_SERVER_BIN")) return env;
#ifdef REACQ_SERVER_BIN
  if (std::filesystem::exists(REACQ_SERVER_BIN)) return REACQ_SERVER_BIN;
#endif
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec && std::filesystem::exists(self.parent_path() / "reacq-server")) {
    return (self.parent_path() / "reacq-server").string();
  }
  return "reacq-server";
}

class ServerProcess {
 public:
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  Status Start(const std::string& bin, const std::string& db, const std::string& dir) {
    port_file_ = dir + "/port";
    log_file_ = dir + "/server.log";
    std::vector<std::string> args = {bin,        "--db",        db,
                                     "--listen", "127.0.0.1:0", "--port-file",
                                     port_file_, "--log-level", "warn"};
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log_file_.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    const int rc = posix_spawn(&pid_, bin.c_str(), &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      pid_ = -1;
      return Unavailable("cannot start " + bin + ": " + std::strerror(rc));
    }
    const auto t0 = Clock::now();
    while (SecondsSince(t0) < 120) {
      std::ifstream in(port_file_);
      int port = 0;
      if (in >> port && port > 0) {
        address_ = "127.0.0.1:" + std::to_string(port);
        return Status::Ok();
      }
      int wstatus = 0;
      if (waitpid(pid_, &wstatus, WNOHANG) == pid_) {
        pid_ = -1;
        return Unavailable("reacq-server exited before listening; its log:\n" + LogTail());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return Unavailable("reacq-server did not listen within 120 s; its log:\n" + LogTail());
  }
  // SIGTERM, then the exit status: "" when it exited 0.
  std::string Stop() {
    if (pid_ <= 0) return "not running";
    kill(pid_, SIGTERM);
    int wstatus = 0;
    waitpid(pid_, &wstatus, 0);
    pid_ = -1;
    if (WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0) return "";
    if (WIFSIGNALED(wstatus)) return "killed by signal " + std::to_string(WTERMSIG(wstatus));
    return "exit status " + std::to_string(WEXITSTATUS(wstatus));
  }
  std::string LogTail() const {
    std::ifstream in(log_file_);
    std::vector<std::string> lines;
    std::string line;
    while (std::getline(in, line)) lines.push_back(line);
    std::string out;
    for (size_t i = lines.size() > 30 ? lines.size() - 30 : 0; i < lines.size(); ++i) {
      out += lines[i] + "\n";
    }
    return out;
  }
  pid_t pid() const { return pid_; }
  const std::string& address() const { return address_; }

 private:
  pid_t pid_ = -1;
  std::string port_file_, log_file_, address_;
};

// One stream: a writer sending frame i at start + i / hz (never catching up in a burst: a
// frame whose slot has passed by more than one period is sent late, not skipped, and counted
// as sent), and this thread reading the responses.
void RunStream(const std::string& address, int index, const std::vector<std::string>& jpegs,
               double hz, const Schedule* schedule, Clock::time_point start, StreamResult* out) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection of its own per stream
  auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  auto stub = v1::Reacquisition::NewStub(channel);
  grpc::ClientContext context;
  auto stream = stub->Detect(&context);
  std::mutex mutex;
  std::thread writer([&] {
    for (int i = 0;; ++i) {
      const double t = i / hz;
      if (t >= schedule->end_s.load()) break;
      std::this_thread::sleep_until(
          start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(t)));
      if (t >= schedule->end_s.load()) break;
      v1::DetectRequest request;
      v1::Frame* frame = request.mutable_frame();
      frame->set_camera_id("soak-" + std::to_string(index));
      frame->set_timestamp_ns(static_cast<int64_t>(1e9 * (1.0 + i / hz)));
      frame->set_sequence(static_cast<uint64_t>(i));
      frame->mutable_image()->set_encoded(jpegs[static_cast<size_t>(i + index * 3) % jpegs.size()]);
      {
        std::lock_guard<std::mutex> lock(mutex);
        out->frames.push_back(FrameRecord{SecondsSince(start), -1, false});
      }
      if (!stream->Write(request)) {
        std::lock_guard<std::mutex> lock(mutex);
        out->frames.pop_back();  // never reached the server: not sent
        break;
      }
    }
    stream->WritesDone();
  });
  v1::DetectResponse response;
  while (stream->Read(&response)) {
    const double now = SecondsSince(start);
    std::lock_guard<std::mutex> lock(mutex);
    ++out->responses;
    out->dropped_total = response.frames_dropped_total();
    out->dropped_sum += response.frames_dropped();
    const uint64_t seq = response.sequence();
    if (seq >= out->frames.size() || out->frames[seq].latency_ms >= 0) {
      ++out->duplicate_or_unknown;
      continue;
    }
    FrameRecord& r = out->frames[seq];
    r.latency_ms = 1000.0 * (now - r.sent_s);
    r.error = response.error_code() != 0;
    ++out->answered;
  }
  writer.join();
  const grpc::Status status = stream->Finish();
  if (!status.ok()) {
    out->status = "code " + std::to_string(status.error_code()) + ": " + status.error_message();
  }
}

// The command line, through the programs' one flags layer (core/common/flags.h): std::nullopt
// to run, else the exit code (0 after --help, 2 for a usage error).
std::optional<int> ParseSoakFlags(int argc, char** argv, SoakFlags* out) {
  SoakFlags& f = *out;
  flags::Parser parser("reacq-bench --soak", kSoakHelp);
  CLI::App& app = parser.app();
  app.add_option("--soak", f.minutes)->required()->check(flags::NumberInRange(0.05, 24 * 60));
  app.add_option("--soak-streams", f.streams)->check(flags::IntInRange(1, 64));
  app.add_option("--soak-hz", f.hz)->check(flags::NumberInRange(0.1, 100));
  app.add_option("--soak-objects", f.objects)->check(flags::IntInRange(1, 1000));
  app.add_option("--soak-rss-tolerance", f.rss_tolerance)->check(flags::NumberInRange(0.001, 10));
  std::string size;
  app.add_option("--soak-size", size);
  app.add_option("--server", f.server_bin);
  app.add_option("--data", f.data_dir);
  parser.AddCheck([&] {
    if (size.empty()) return std::string();
    char x = 0, rest = 0;
    if (std::sscanf(size.c_str(), "%d%c%d%c", &f.width, &x, &f.height, &rest) != 3 || x != 'x' ||
        f.width < 16 || f.height < 16 || f.width > 4096 || f.height > 4096) {
      return "--soak-size: needs WIDTHxHEIGHT within 16..4096, got \"" + size + "\"";
    }
    return std::string();
  });
  return parser.Parse(argc, argv, std::cout, std::cerr);
}

}  // namespace

bool WantsSoak(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--soak") return true;
  }
  return false;
}

int SoakMain(int argc, char** argv) {
  SoakFlags flags;
  if (const std::optional<int> rc = ParseSoakFlags(argc, argv, &flags)) return *rc;
  if (!std::filesystem::exists(flags.data_dir + "/sequences")) {
    std::cout << "reacq-bench: skipped: the shared data (" << flags.data_dir
              << "/sequences) is absent\n";
    return 0;
  }
  const double seconds = flags.minutes * 60.0;

  // The database: N objects x 1 view, into a SQLite file the server then opens.
  char dir_template[] = "/tmp/reacq-soak-XXXXXX";
  if (mkdtemp(dir_template) == nullptr) {
    Say("error: mkdtemp failed");
    return 1;
  }
  const std::string dir = dir_template;
  struct Cleanup {
    std::string dir;
    ~Cleanup() {
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
  } cleanup{dir};
  const std::string db_path = dir + "/soak.db";
  const EngineOptions engine = EngineOptions::Defaults();
  FramePool pool(flags.data_dir, engine.features);
  std::vector<std::string> jpegs;
  {
    const auto t0 = Clock::now();
    StatusOr<Database> db = BuildDatabase(DatabaseSpec{flags.objects, 1}, &pool);
    if (!db.ok()) {
      Say("error: database: " + db.status().ToString());
      return 1;
    }
    StatusOr<std::unique_ptr<ObjectStore>> store = OpenSqliteStore(db_path);
    if (!store.ok()) {
      Say("error: " + store.status().ToString());
      return 1;
    }
    const Status filled = FillStore(*db, store->get());
    if (!filled.ok()) {
      Say("error: filling the store: " + filled.ToString());
      return 1;
    }
    Say(std::to_string(db->objects.size()) + " objects, " + std::to_string(db->total_views) +
        " views, " + std::to_string(db->total_keypoints) + " keypoints in " + db_path + " (" +
        Fmt(SecondsSince(t0), 1) + " s)");
    // The frames the streams send: frames of the segments the objects come from (so objects
    // are detected, views augmented, tracks kept) and two textured scenes holding none of them.
    std::vector<std::string> paths;
    const std::vector<Segment> segments = DefaultSegments();
    for (size_t s = 0; s < std::min<size_t>(segments.size(), 4); ++s) {
      for (int k : {1, 4, 8}) {
        char name[32];
        std::snprintf(name, sizeof(name), "%06d.jpg", segments[s].start + k * segments[s].step);
        paths.push_back(flags.data_dir + "/sequences/" + segments[s].sequence + "/frames/" + name);
      }
    }
    paths.push_back(flags.data_dir + "/sequences/oxford_graf/frames/000003.jpg");
    paths.push_back(flags.data_dir + "/sequences/oxford_leuven/frames/000002.jpg");
    for (const std::string& p : paths) {
      StatusOr<cv::Mat> image = LoadFrame(p);
      if (!image.ok()) continue;
      cv::Mat sized;
      cv::resize(*image, sized, cv::Size(flags.width, flags.height), 0, 0, cv::INTER_AREA);
      std::vector<uchar> buf;
      cv::imencode(".jpg", sized, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
      jpegs.emplace_back(buf.begin(), buf.end());
    }
    if (jpegs.empty()) {
      Say("error: no query frames could be read");
      return 1;
    }
  }

  ServerProcess server;
  const std::string bin = FindServer(flags.server_bin);
  const Status started = server.Start(bin, db_path, dir);
  if (!started.ok()) {
    Say("error: " + started.ToString());
    return 1;
  }
  Say("reacq-server pid " + std::to_string(server.pid()) + " on " + server.address() + ", " +
      std::to_string(flags.streams) + " streams x " + Fmt(flags.hz, 1) + " Hz, " +
      std::to_string(jpegs.size()) + " distinct " + std::to_string(flags.width) + "x" +
      std::to_string(flags.height) + " JPEG frames, " + Fmt(seconds, 0) + " s");

  // RSS every second.
  std::vector<std::pair<double, int64_t>> rss;  // (s since start, kB)
  std::atomic<bool> done{false};
  const auto start = Clock::now() + std::chrono::milliseconds(200);
  std::thread sampler([&] {
    for (int k = 0;; ++k) {
      std::this_thread::sleep_until(start + std::chrono::seconds(k));
      if (done) break;
      const int64_t kb = ReadVmRssKb(server.pid());
      if (kb > 0) rss.emplace_back(SecondsSince(start), kb);
    }
  });
  const int64_t rss_before_kb = ReadVmRssKb(server.pid());
  std::vector<StreamResult> results(static_cast<size_t>(flags.streams));
  Schedule schedule;
  std::vector<std::thread> streams;
  for (int s = 0; s < flags.streams; ++s) {
    streams.emplace_back(RunStream, server.address(), s, std::cref(jpegs), flags.hz, &schedule,
                         start, &results[static_cast<size_t>(s)]);
  }
  // Warm-up: until every stream has had kWarmAnswers frames answered (the server's frame cache
  // holds frame_cache_per_camera = 8 frames per camera and fills while it processes them; tracks
  // start), at most kMaxWarmS. The soak's MINUTES and its reference time count from its end.
  constexpr int64_t kWarmAnswers = 10;
  constexpr double kMaxWarmS = 180;
  double warm_s = 0;
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    bool all = true;
    for (const StreamResult& r : results) all = all && r.answered.load() >= kWarmAnswers;
    warm_s = SecondsSince(start);
    if (all || warm_s >= kMaxWarmS) break;
  }
  schedule.end_s = warm_s + seconds;
  const bool warmed = warm_s < kMaxWarmS;
  const double reference_s = warm_s + std::min(60.0, seconds / 3.0);
  Say("warm-up " + std::string(warmed ? "done" : "NOT done (a stream had fewer answers)") +
      " after " + Fmt(warm_s, 1) + " s; the soak runs " + Fmt(seconds, 0) + " s from there");
  for (auto& t : streams) t.join();
  const double streams_s = SecondsSince(start);
  done = true;
  sampler.join();
  // The server's own counts, to check against the streams'.
  v1::ServerInfo info;
  grpc::Status info_status;
  {
    auto stub = v1::Reacquisition::NewStub(
        grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    info_status = stub->GetServerInfo(&context, v1::GetServerInfoRequest(), &info);
  }
  const pid_t server_pid = server.pid();
  const std::string exit = server.Stop();

  // --- Accounting --------------------------------------------------------------------------
  std::vector<std::string> failures;
  int64_t sent = 0, answered = 0, errors = 0, dropped = 0;
  for (size_t s = 0; s < results.size(); ++s) {
    const StreamResult& r = results[s];
    int64_t answered_here = 0;
    for (const FrameRecord& f : r.frames) answered_here += f.latency_ms >= 0 ? 1 : 0;
    sent += static_cast<int64_t>(r.frames.size());
    answered += answered_here;
    dropped += static_cast<int64_t>(r.dropped_total);
    for (const FrameRecord& f : r.frames) errors += f.error ? 1 : 0;
    const int64_t unaccounted = static_cast<int64_t>(r.frames.size()) - answered_here -
                                static_cast<int64_t>(r.dropped_total);
    if (!r.status.empty()) failures.push_back("stream " + std::to_string(s) + " ended " + r.status);
    if (unaccounted != 0) {
      failures.push_back("stream " + std::to_string(s) + ": " + std::to_string(r.frames.size()) +
                         " sent, " + std::to_string(answered_here) + " answered, " +
                         std::to_string(r.dropped_total) +
                         " reported dropped: " + std::to_string(unaccounted) + " unaccounted for");
    }
    if (r.duplicate_or_unknown != 0) {
      failures.push_back("stream " + std::to_string(s) + ": " +
                         std::to_string(r.duplicate_or_unknown) +
                         " responses for frames never sent or already answered");
    }
    if (r.dropped_sum != r.dropped_total) {
      failures.push_back("stream " + std::to_string(s) + ": frames_dropped sums to " +
                         std::to_string(r.dropped_sum) + ", frames_dropped_total says " +
                         std::to_string(r.dropped_total));
    }
  }
  if (!exit.empty()) failures.push_back("reacq-server did not exit cleanly: " + exit);
  if (!info_status.ok()) {
    failures.push_back("GetServerInfo: " + info_status.error_message());
  } else {
    if (info.frames_dropped() != dropped) {
      failures.push_back("the server counted " + std::to_string(info.frames_dropped()) +
                         " frames dropped, the streams were told " + std::to_string(dropped));
    }
    if (info.frames_processed() + errors != answered) {
      failures.push_back("the server counted " + std::to_string(info.frames_processed()) +
                         " frames processed (+ " + std::to_string(errors) +
                         " failed), the streams got " + std::to_string(answered) + " answers");
    }
  }

  // --- Table per minute ----------------------------------------------------------------------
  const int minutes = static_cast<int>(std::ceil((streams_s - warm_s) / 60.0 - 1e-9));
  std::printf(
      "\nreacq-bench --soak %s: %d streams x %.1f Hz, %d objects, reacq-server pid %d\n"
      "  %-9s %7s %8s %7s %7s %8s %8s %9s %9s %9s\n",
      Fmt(flags.minutes, 2).c_str(), flags.streams, flags.hz, flags.objects,
      static_cast<int>(server_pid), "minute", "sent", "answered", "errors", "dropped", "p50 ms",
      "p99 ms", "RSS MB", "RSS min", "RSS max");
  int64_t per_minute_answered_total = 0;
  for (int m = -1; m < std::max(minutes, 1); ++m) {  // -1: the warm-up
    const double t0 = m < 0 ? 0 : warm_s + 60.0 * m;
    const double t1 = m < 0 ? warm_s : warm_s + 60.0 * (m + 1);
    int64_t m_sent = 0, m_answered = 0, m_errors = 0;
    std::vector<double> latencies;
    for (const StreamResult& r : results) {
      for (const FrameRecord& f : r.frames) {
        if (f.sent_s < t0 || f.sent_s >= t1) continue;
        ++m_sent;
        if (f.latency_ms >= 0) {
          ++m_answered;
          latencies.push_back(f.latency_ms);
          m_errors += f.error ? 1 : 0;
        }
      }
    }
    per_minute_answered_total += m_answered;
    int64_t lo = -1, hi = -1, last = -1;
    for (const auto& [t, kb] : rss) {
      if (t < t0 || t >= t1) continue;
      lo = lo < 0 ? kb : std::min(lo, kb);
      hi = std::max(hi, kb);
      last = kb;
    }
    const std::string row = m < 0 ? "warm-up" : std::to_string(m + 1);
    std::printf("  %-9s %7lld %8lld %7lld %7lld %8s %8s %9s %9s %9s\n", row.c_str(),
                static_cast<long long>(m_sent), static_cast<long long>(m_answered),
                static_cast<long long>(m_errors), static_cast<long long>(m_sent - m_answered),
                Fmt(Percentile(latencies, 0.5)).c_str(), Fmt(Percentile(latencies, 0.99)).c_str(),
                Fmt(last / 1024.0, 1).c_str(), Fmt(lo / 1024.0, 1).c_str(),
                Fmt(hi / 1024.0, 1).c_str());
  }
  std::vector<double> all;
  for (const StreamResult& r : results) {
    for (const FrameRecord& f : r.frames) {
      if (f.latency_ms >= 0) all.push_back(f.latency_ms);
    }
  }
  std::printf("  %-9s %7lld %8lld %7lld %7lld %8s %8s\n", "total", static_cast<long long>(sent),
              static_cast<long long>(answered), static_cast<long long>(errors),
              static_cast<long long>(dropped), Fmt(Percentile(all, 0.5)).c_str(),
              Fmt(Percentile(all, 0.99)).c_str());
  std::printf(
      "  (dropped per minute: frames sent in that minute and never answered; the total is "
      "the server's frames_dropped_total summed over the streams, checked to match)\n");
  if (per_minute_answered_total != answered) {
    failures.push_back("per-minute answered frames do not add up");
  }

  // --- RSS --------------------------------------------------------------------------------------
  {
    std::string line = "  RSS MB every 10 s:";
    double next = 0;
    for (const auto& [t, kb] : rss) {
      if (t + 0.5 < next) continue;
      line += " " + Fmt(kb / 1024.0, 0);
      next += 10;
    }
    std::printf("%s\n", line.c_str());
  }
  int64_t reference_kb = -1, after_lo = -1, after_hi = -1, peak = -1;
  double lo_t = 0, hi_t = 0;
  for (const auto& [t, kb] : rss) {
    peak = std::max(peak, kb);
    if (reference_kb < 0 && t >= reference_s - 0.5) {
      reference_kb = kb;
      continue;
    }
    if (reference_kb < 0) continue;
    if (after_lo < 0 || kb < after_lo) {
      after_lo = kb;
      lo_t = t;
    }
    if (kb > after_hi) {
      after_hi = kb;
      hi_t = t;
    }
  }
  std::printf(
      "  RSS: %zu samples, before the streams %s MB, peak %s MB; at %.0f s (reference) %s MB, "
      "after it %s MB (at %.0f s) .. %s MB (at %.0f s): %s%% .. %s%%, allowed +-%s%%\n",
      rss.size(), Fmt(rss_before_kb / 1024.0, 1).c_str(), Fmt(peak / 1024.0, 1).c_str(),
      reference_s, Fmt(reference_kb / 1024.0, 1).c_str(), Fmt(after_lo / 1024.0, 1).c_str(), lo_t,
      Fmt(after_hi / 1024.0, 1).c_str(), hi_t,
      Fmt(100.0 * (static_cast<double>(after_lo) / static_cast<double>(reference_kb) - 1), 1)
          .c_str(),
      Fmt(100.0 * (static_cast<double>(after_hi) / static_cast<double>(reference_kb) - 1), 1)
          .c_str(),
      Fmt(100 * flags.rss_tolerance, 0).c_str());
  if (reference_kb <= 0 || after_lo <= 0) {
    failures.push_back("too few RSS samples after the reference time");
  } else {
    const double lo_ratio = static_cast<double>(after_lo) / static_cast<double>(reference_kb);
    const double hi_ratio = static_cast<double>(after_hi) / static_cast<double>(reference_kb);
    if (hi_ratio > 1 + flags.rss_tolerance || lo_ratio < 1 - flags.rss_tolerance) {
      failures.push_back("RSS left +-" + Fmt(100 * flags.rss_tolerance, 0) +
                         "% of its value at the reference time");
    }
  }
  if (answered == 0) failures.push_back("no frame was answered");
  if (!warmed) failures.push_back("the warm-up did not end within " + Fmt(kMaxWarmS, 0) + " s");
  std::printf(
      "  every frame sent is answered or reported dropped: %s; the server: %lld "
      "processed, %lld dropped, %d objects, %d views at the end\n",
      sent == answered + dropped ? "yes" : "NO", static_cast<long long>(info.frames_processed()),
      static_cast<long long>(info.frames_dropped()), info.num_objects(), info.num_views());
  std::fflush(stdout);
  for (const std::string& f : failures) Say("FAIL: " + f);
  if (!failures.empty()) {
    Say("reacq-server log (tail):\n" + server.LogTail());
    return 1;
  }
  Say("ok");
  return 0;
}

}  // namespace reacq::bench
