// reacq-bench (issue 6): what a frame costs beyond its own SIFT extraction as the database grows,
// what a view costs in memory and in loading, and what the server costs over loopback. Every
// figure is printed with its ratio to SIFT extraction of the same frames measured in the same
// run; each timing is the median of --repeats runs. A measurement, not a test: timings on a
// shared machine vary, so nothing here fails on a slow figure (the ctest checks only that it ran).
#include <malloc.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/common/allocator.h"
#include "core/common/flags.h"
#include "core/engine/reacquirer.h"
#include "core/geometry/homography.h"
#include "core/matching/index.h"
#include "core/reasoning/reasoning.h"
#include "tests/bench/bench_data.h"
#include "tests/bench/bench_server.h"
#include "tests/bench/bench_soak.h"
#include "tests/bench/bench_store.h"

#ifndef REACQ_DATA_DIR
#define REACQ_DATA_DIR "../shared/data"
#endif
#ifndef REACQ_SOURCE_DIR
#define REACQ_SOURCE_DIR "."
#endif

namespace reacq::bench {
namespace {

using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
// CPU time of every thread of the process, ms: unlike wall time, it does not grow when other
// programs share the cores (the bench runs nothing else while it times a figure).
double ProcessCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}
double NowMs() {
  return std::chrono::duration<double, std::milli>(Clock::now().time_since_epoch()).count();
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double Mean(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

// Resident set size, bytes (/proc/self/statm, second field).
int64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  int64_t size = 0, resident = 0;
  statm >> size >> resident;
  return resident * static_cast<int64_t>(sysconf(_SC_PAGESIZE));
}
// Bytes in use in the main malloc arena plus mmapped blocks (what the calling thread allocated).
int64_t HeapInUseBytes() {
  const struct mallinfo2 mi = mallinfo2();
  return static_cast<int64_t>(mi.uordblks + mi.hblkhd);
}
void TrimHeap() { malloc_trim(0); }

// The 1-minute load average: on a shared machine, what else was running.
double LoadAverage() {
  std::ifstream in("/proc/loadavg");
  double one = std::nan("");
  in >> one;
  return one;
}

// perf's control FIFO (perf record -D -1 --control fifo:CTL,ACK): profile only one phase.
class PerfControl {
 public:
  explicit PerfControl(const std::string& path) {
    if (!path.empty()) ctl_.open(path);
  }
  void Enable() { Send("enable"); }
  void Disable() { Send("disable"); }

 private:
  void Send(const char* command) {
    if (ctl_.is_open()) ctl_ << command << std::endl;
  }
  std::ofstream ctl_;
};

void Log(const std::string& message) { std::cerr << "reacq-bench: " << message << std::endl; }
[[noreturn]] void Die(const std::string& message) {
  Log("error: " + message);
  std::exit(1);
}
template <typename T>
T OrDie(StatusOr<T> v, const std::string& what) {
  if (!v.ok()) Die(what + ": " + v.status().ToString());
  return std::move(*v);
}
void OrDie(const Status& s, const std::string& what) {
  if (!s.ok()) Die(what + ": " + s.ToString());
}

const char* kHelp =
    R"(reacq-bench: per-frame cost of the Reacq engine against SIFT extraction of the same frame.

Builds databases of N objects x M views from the shared real sequences (frames scaled to
1296x964; an object is one grid cell of a sequence segment, its views that cell in M frames),
then measures, in one run: SIFT extraction of the query frames; Detect per frame for each
database and matcher; Teach and add-view; resident memory per view; loading a 1,000-view
database through the memory store and the SQLite store; frames/s through an in-process
reacq-server over loopback (JPEG frames, one and two Detect streams) against the engine called
in-process on the same frames. Each timing is the median of --repeats runs. Augmentation is off
so that the databases stay as built.

Usage: reacq-bench [flags]
  --quick                  short run for CI (< 60 s): 1x1 and 10x10, one repeat, few frames
  --json                   print one JSON object on stdout (the table goes to stderr)
  --matcher M              index | exhaustive | both (default both; exhaustive only up to
                           --exhaustive-max-views views: it is linear in views)
  --sizes LIST             databases, e.g. 1x1,10x10,100x10 (default: 1,10,100 x 1,4,10)
  --repeats N              timed runs per figure (default 5; --quick 1)
  --queries N              query frames, 1..3 (default 3; --quick 1)
  --stream-frames N        frames per stream for the fps figures (default 16; --quick 4)
  --window N               frames in flight per Detect stream (default 2)
  --exhaustive-max-views N largest database measured with the exhaustive matcher (default 40)
  --fps-db NxM             database of the fps figures (default: the largest; --quick 1x1)
  --threads N              OpenCV threads (default: OpenCV's choice, all cores)
  --detect-only            only SIFT and Detect (for profiling under perf or callgrind)
  --index-stats            also time the index query and RANSAC of the largest database apart,
                           single-threaded, through the public DescriptorIndex and RANSAC APIs
  --no-server              skip the server and in-process fps figures
  --tls-cert F --tls-key F --tls-ca F
                           the server figures over TLS: the in-process server serves cert/key,
                           the streams trust the CA (scripts/make-dev-certs.sh makes a set)
  --no-sqlite              skip loading through the SQLite store
  --replicate K            also load K copies of the largest database (e.g. 1000x10 x 10 =
                           100,000 views) through the SQLite store, for the memory per view
                           and the load time at that size (the views repeat; the shared data
                           holds fewer distinct cells)
  --pg URI                 also load through the PostgreSQL store (postgresql://...; default
                           $REACQ_BENCH_PG_URI): an EMPTY database, filled with the largest
                           database's objects and emptied again at the end
  --option NAME=VALUE      set an engine option (as reacq-eval's flags, e.g.
                           index_leaves_checked=6); repeatable
  --variant NAME=VALUE[+NAME=VALUE...]
                           also time Detect with the index matcher and these options, on the
                           same databases and paired SIFT runs (row index+NAME=VALUE);
                           repeatable
  --default-malloc         keep glibc's default malloc settings (the programs set one arena
                           and raise the mmap/trim thresholds, see core/common/allocator.h):
                           for measuring what that saves
  --perf-ctl FIFO          write enable/disable to perf's control FIFO around one phase
  --perf-phase P           detect (the timed Detect runs, default), load (Reacquirer::Create),
                           inprocess or server (the frames/s runs)
  --soak MINUTES           instead: sustained load through a real reacq-server process
                           (reacq-bench --soak 1 --help)
  --store-fps              instead: Detect throughput with each object store in the path
                           (SQLite, PostgreSQL with --pg), writes queued or under the lock
                           (reacq-bench --store-fps --help)
  --data DIR               shared data directory (default )" REACQ_DATA_DIR R"()
  --help                   this text

Exit status: 0 ok; 1 a measurement could not be made (missing data, a failed call); 2 usage
error (malformed command line).
)";

struct Flags {
  bool quick = false;
  std::vector<std::pair<std::string, std::string>> options;  // --option NAME=VALUE
  bool default_malloc = false;
  bool json = false;
  std::string matcher = "both";
  std::vector<DatabaseSpec> sizes;
  int repeats = 5;
  int queries = 3;
  int stream_frames = 16;
  int window = 2;
  int exhaustive_max_views = 40;
  int threads = -1;
  std::string fps_db;  // "" = the largest
  bool detect_only = false;
  bool index_stats = false;
  bool server = true;
  BenchTls tls;
  bool sqlite = true;
  int replicate = 0;
  std::vector<std::string> variants;  // --variant
  std::string pg_uri;
  std::string data_dir = REACQ_DATA_DIR;
  std::string perf_ctl;
  std::string perf_phase = "detect";
};

// "1x1,10x10" -> the databases; "" when well-formed, else what is wrong.
std::string ParseSizes(const std::string& s, std::vector<DatabaseSpec>* out) {
  out->clear();
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    DatabaseSpec spec;
    char x = 0;
    std::stringstream is(item);
    if (!(is >> spec.objects >> x >> spec.views) || x != 'x' || !is.eof() || spec.objects < 1 ||
        spec.views < 1 || spec.views > 10) {
      return "--sizes: bad item '" + item + "' (want NxM, M in 1..10)";
    }
    out->push_back(spec);
  }
  return out->empty() ? "--sizes: no database given" : "";
}

// The command line, through the programs' one flags layer (core/common/flags.h): std::nullopt
// to run, else the exit code (0 after --help, 2 for a usage error).
std::optional<int> ParseFlags(int argc, char** argv, Flags* out) {
  Flags& f = *out;
  flags::Parser parser("reacq-bench", kHelp);
  CLI::App& app = parser.app();
  std::string sizes;
  app.add_flag("--quick", f.quick);
  app.add_flag("--json", f.json);
  app.add_option("--matcher", f.matcher)->check(CLI::IsMember({"index", "exhaustive", "both"}));
  app.add_option("--sizes", sizes);
  CLI::Option* repeats = app.add_option("--repeats", f.repeats)->check(flags::IntAtLeast(1));
  CLI::Option* queries = app.add_option("--queries", f.queries)->check(flags::IntInRange(1, 3));
  CLI::Option* frames =
      app.add_option("--stream-frames", f.stream_frames)->check(flags::IntAtLeast(2));
  app.add_option("--window", f.window)->check(flags::IntAtLeast(1));
  CLI::Option* exhaustive =
      app.add_option("--exhaustive-max-views", f.exhaustive_max_views)->check(flags::IntAtLeast(1));
  app.add_option("--fps-db", f.fps_db);
  app.add_option("--threads", f.threads)->check(flags::IntAtLeast(1));
  app.add_flag("--detect-only", f.detect_only);
  app.add_flag("--index-stats", f.index_stats);
  app.add_flag("--no-server", [&f](int64_t) { f.server = false; });
  app.add_option("--tls-cert", f.tls.cert_file);
  app.add_option("--tls-key", f.tls.key_file);
  app.add_option("--tls-ca", f.tls.ca_file);
  app.add_flag("--no-sqlite", [&f](int64_t) { f.sqlite = false; });
  app.add_option("--replicate", f.replicate)->check(flags::IntAtLeast(2));
  app.add_option("--variant", f.variants)
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("--pg", f.pg_uri);
  std::vector<std::string> options;
  app.add_option("--option", options)
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_flag("--default-malloc", f.default_malloc);
  app.add_option("--perf-ctl", f.perf_ctl);
  app.add_option("--perf-phase", f.perf_phase)
      ->check(CLI::IsMember({"detect", "load", "inprocess", "server"}));
  app.add_option("--data", f.data_dir);
  parser.AddCheck([&] {
    if (!sizes.empty()) return ParseSizes(sizes, &f.sizes);
    return std::string();
  });
  parser.AddCheck([&] {
    for (const std::string& kv : options) {
      const size_t eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) return "--option " + kv + ": want NAME=VALUE";
      f.options.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    }
    return std::string();
  });
  parser.AddCheck([&f] {
    const bool cert = !f.tls.cert_file.empty(), key = !f.tls.key_file.empty(),
               ca = !f.tls.ca_file.empty();
    return cert == key && cert == ca ? "" : "--tls-cert, --tls-key and --tls-ca go together";
  });
  if (const std::optional<int> rc = parser.Parse(argc, argv, std::cout, std::cerr)) return rc;
  if (f.quick) {
    if (repeats->count() == 0) f.repeats = 1;
    if (queries->count() == 0) f.queries = 1;
    if (frames->count() == 0) f.stream_frames = 3;
    if (f.fps_db.empty()) f.fps_db = "1x1";
    if (sizes.empty()) (void)ParseSizes("1x1,10x10", &f.sizes);
    if (exhaustive->count() == 0) f.exhaustive_max_views = 1;
  }
  if (f.sizes.empty()) {
    (void)ParseSizes("1x1,1x4,1x10,10x1,10x4,10x10,100x1,100x4,100x10", &f.sizes);
  }
  return std::nullopt;
}

std::vector<std::pair<std::string, std::string>> g_engine_options;  // from --option

// `matcher` is "index", "exhaustive", or a --variant: "index+NAME=VALUE+..." (the index
// matcher with those options on top of --option's).
EngineOptions OptionsFor(const std::string& matcher) {
  EngineOptions o = EngineOptions::Defaults();
  for (const auto& [name, value] : g_engine_options) {
    const Status s = SetOption(&o, name, value);
    if (!s.ok()) Die("--option " + name + "=" + value + ": " + s.message());
  }
  std::stringstream parts(matcher);
  std::string kind, kv;
  std::getline(parts, kind, '+');
  while (std::getline(parts, kv, '+')) {
    const size_t eq = kv.find('=');
    if (eq == std::string::npos || eq == 0) Die("--variant " + matcher + ": want NAME=VALUE");
    const Status s = SetOption(&o, kv.substr(0, eq), kv.substr(eq + 1));
    if (!s.ok()) Die("--variant " + matcher + ": " + s.message());
  }
  o.matcher = kind;
  o.augmentation.enabled = false;  // keep the databases as built
  return o;
}

// The query frames: one inside the first segment (its objects are in view: detections and
// RANSAC), two textured Oxford scenes that hold none of the objects (rejection cost).
std::vector<std::string> QueryPaths(const std::string& data) {
  return {data + "/sequences/otb_liquor/frames/000008.jpg",
          data + "/sequences/oxford_graf/frames/000003.jpg",
          data + "/sequences/oxford_leuven/frames/000002.jpg"};
}

struct DetectFigure {
  std::string matcher;
  DatabaseSpec spec;
  int64_t views = 0;
  int64_t descriptors = 0;
  double keypoints_per_view = 0;
  double detect_ms = 0;              // mean over query frames of the median wall time of Detect
  double detect_cpu_ms = 0;          // the same for the process CPU time of Detect
  std::vector<double> per_query_ms;  // median wall time per query frame
  double sift_ms = 0;                // SIFT of the same frames, paired with each Detect run
  double sift_cpu_ms = 0;
  std::vector<double> per_query_sift_ms;
  double ratio() const { return detect_ms / sift_ms; }
  double cpu_ratio() const { return detect_cpu_ms / sift_cpu_ms; }
  double extract_ms = 0;  // DetectResult::extract_ms, same aggregation
  double match_ms = 0;    // DetectResult::match_ms
  // Of the wall time, by stage (DetectResult, same aggregation): the index's search, its exact
  // rematch of the shortlist, the global candidates' verification (RANSAC and its checks), and
  // the rest (tracks, guided matching, reasoning, growth: detect_ms less the stages before).
  double index_ms = 0;
  double rematch_ms = 0;
  double verify_ms = 0;
  double shortlisted = 0;  // views per frame, same aggregation
  double rematched = 0;
  double verified = 0;
  double rest_ms() const { return detect_ms - extract_ms - index_ms - rematch_ms - verify_ms; }
  double load_ms = 0;  // Reacquirer::Create over the memory store (one run)
  int detections_q0 = 0;
  std::set<int64_t> objects_q0;  // the objects detected in query 0 (first Detect, no followed)
  int64_t rss_delta = 0;         // Create
  int64_t heap_delta = 0;        // Create
  int64_t heap_after_detect_delta = 0;
};

std::string Fmt(double v, int decimals = 1) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", decimals, v);
  return b;
}

}  // namespace

int Main(int argc, char** argv) {
  Flags flags;
  if (const std::optional<int> rc = ParseFlags(argc, argv, &flags)) return *rc;
  if (!flags.default_malloc) ConfigureAllocatorForFrames();
  g_engine_options = flags.options;        // as reacq-server does
  spdlog::set_level(spdlog::level::warn);  // the engine logs each teach at info
  if (flags.threads > 0) cv::setNumThreads(flags.threads);
  const auto run_start = Clock::now();
  const double load_average_start = LoadAverage();
  std::ostream& table = flags.json ? std::cerr : std::cout;

  const EngineOptions base = OptionsFor("index");
  PerfControl perf(flags.perf_ctl);
  FramePool pool(flags.data_dir, base.features);

  // --- SIFT of the query frames -------------------------------------------------------------
  std::vector<const SourceFrame*> queries;
  const std::vector<std::string> query_paths = QueryPaths(flags.data_dir);
  for (int q = 0; q < flags.queries; ++q) {
    queries.push_back(OrDie(pool.GetPath(query_paths[static_cast<size_t>(q)]), "query frame"));
  }
  std::vector<double> sift_per_query, sift_cpu_per_query;
  std::vector<int> features_per_query;
  for (const SourceFrame* q : queries) {
    std::vector<double> t, cpu;
    for (int r = 0; r < flags.repeats; ++r) {
      const auto t0 = Clock::now();
      const double c0 = ProcessCpuMs();
      OrDie(ExtractFeatures(q->image, base.features), "SIFT");
      t.push_back(MsSince(t0));
      cpu.push_back(ProcessCpuMs() - c0);
    }
    sift_per_query.push_back(Median(t));
    sift_cpu_per_query.push_back(Median(cpu));
    features_per_query.push_back(q->features.size());
  }
  const double sift_ms = Mean(sift_per_query);
  const double sift_cpu_ms = Mean(sift_cpu_per_query);
  double sift_ms_1thread = std::nan("");
  if (!flags.detect_only) {
    const int threads = cv::getNumThreads();
    cv::setNumThreads(1);
    std::vector<double> t;
    for (int r = 0; r < flags.repeats; ++r) {
      const auto t0 = Clock::now();
      OrDie(ExtractFeatures(queries[0]->image, base.features), "SIFT");
      t.push_back(MsSince(t0));
    }
    sift_ms_1thread = Median(t);
    cv::setNumThreads(threads);
  }
  Log("SIFT " + Fmt(sift_ms) + " ms per frame (" + std::to_string(features_per_query[0]) +
      " keypoints in query 0)");

  // --- Detect per database and matcher ------------------------------------------------------
  std::vector<std::string> matchers;
  if (flags.matcher == "both" || flags.matcher == "index") matchers.push_back("index");
  if (flags.matcher == "both" || flags.matcher == "exhaustive") matchers.push_back("exhaustive");
  for (const std::string& v : flags.variants) matchers.push_back("index+" + v);
  std::vector<DetectFigure> figures;
  std::vector<std::string> skipped;
  const Database* largest = nullptr;
  std::vector<std::unique_ptr<Database>> databases;
  for (const DatabaseSpec& spec : flags.sizes) {
    databases.push_back(std::make_unique<Database>(
        OrDie(BuildDatabase(spec, &pool, 50, query_paths), "database " + spec.Key())));
    const Database& db = *databases.back();
    if (largest == nullptr || db.total_views > largest->total_views) largest = &db;
    for (const std::string& matcher : matchers) {
      if (matcher == "exhaustive" && db.total_views > flags.exhaustive_max_views) {
        skipped.push_back("exhaustive " + spec.Key());
        continue;
      }
      DetectFigure fig;
      fig.matcher = matcher;
      fig.spec = spec;
      fig.views = db.total_views;
      fig.descriptors = db.total_keypoints;
      fig.keypoints_per_view =
          static_cast<double>(db.total_keypoints) / static_cast<double>(db.total_views);
      MemoryObjectStore store;
      OrDie(FillStore(db, &store), "store");
      TrimHeap();
      const int64_t rss0 = ResidentBytes(), heap0 = HeapInUseBytes();
      if (flags.perf_phase == "load") perf.Enable();
      const auto t0 = Clock::now();
      std::unique_ptr<Reacquirer> engine =
          OrDie(Reacquirer::Create(OptionsFor(matcher), &store), "engine");
      fig.load_ms = MsSince(t0);
      if (flags.perf_phase == "load") perf.Disable();
      TrimHeap();
      fig.rss_delta = ResidentBytes() - rss0;
      fig.heap_delta = HeapInUseBytes() - heap0;
      // Warm-up (first-call allocations), then the timed runs.
      Frame warm;
      warm.image = queries[0]->image;
      const DetectResult first = OrDie(engine->Detect(warm), "Detect");
      fig.detections_q0 = static_cast<int>(first.detections.size());
      for (const Detection& d : first.detections) fig.objects_q0.insert(d.object_id);
      fig.heap_after_detect_delta = HeapInUseBytes() - heap0;
      // Each Detect is paired with a SIFT extraction of the same frame just before it, so that the
      // ratio holds even when the load of a shared machine drifts during the run.
      std::vector<double> wall_q, cpu_q, extract_q, match_q, sift_q, sift_cpu_q;
      std::vector<double> index_q, rematch_q, verify_q, shortlisted_q, rematched_q, verified_q;
      for (size_t q = 0; q < queries.size(); ++q) {
        std::vector<double> wall, cpu, extract, match, sift, sift_cpu;
        std::vector<double> index, rematch, verify, shortlisted, rematched, verified;
        for (int r = 0; r < flags.repeats; ++r) {
          const auto t2 = Clock::now();
          const double c2 = ProcessCpuMs();
          OrDie(ExtractFeatures(queries[q]->image, base.features), "SIFT");
          sift.push_back(MsSince(t2));
          sift_cpu.push_back(ProcessCpuMs() - c2);
          if (flags.perf_phase == "detect") perf.Enable();
          Frame frame;
          frame.image = queries[q]->image;
          // Two seconds apart: past track_max_step_s (a cut), so no track joins the repeats and
          // each Detect is a reacquisition, the cost measured here (with 1 ms spacing every
          // repeat was a tracked frame, with guided matching of every view of every object
          // found in q0: 2.3x SIFT at 100x10 instead of 1.4x).
          frame.timestamp_ns = 2000000000LL * (static_cast<int64_t>(q) * 1000 + r + 2);
          const auto t1 = Clock::now();
          const double c1 = ProcessCpuMs();
          const DetectResult res = OrDie(engine->Detect(frame), "Detect");
          wall.push_back(MsSince(t1));
          cpu.push_back(ProcessCpuMs() - c1);
          if (flags.perf_phase == "detect") perf.Disable();
          extract.push_back(res.extract_ms);
          match.push_back(res.match_ms);
          index.push_back(res.index_ms);
          rematch.push_back(res.rematch_ms);
          verify.push_back(res.verify_ms);
          shortlisted.push_back(res.index_shortlisted);
          rematched.push_back(res.index_rematched);
          verified.push_back(res.views_verified);
        }
        index_q.push_back(Median(index));
        rematch_q.push_back(Median(rematch));
        verify_q.push_back(Median(verify));
        shortlisted_q.push_back(Median(shortlisted));
        rematched_q.push_back(Median(rematched));
        verified_q.push_back(Median(verified));
        sift_q.push_back(Median(sift));
        sift_cpu_q.push_back(Median(sift_cpu));
        wall_q.push_back(Median(wall));
        cpu_q.push_back(Median(cpu));
        extract_q.push_back(Median(extract));
        match_q.push_back(Median(match));
      }
      fig.detect_ms = Mean(wall_q);
      fig.sift_ms = Mean(sift_q);
      fig.sift_cpu_ms = Mean(sift_cpu_q);
      fig.per_query_sift_ms = sift_q;
      fig.detect_cpu_ms = Mean(cpu_q);
      fig.per_query_ms = wall_q;
      fig.extract_ms = Mean(extract_q);
      fig.match_ms = Mean(match_q);
      fig.index_ms = Mean(index_q);
      fig.rematch_ms = Mean(rematch_q);
      fig.verify_ms = Mean(verify_q);
      fig.shortlisted = Mean(shortlisted_q);
      fig.rematched = Mean(rematched_q);
      fig.verified = Mean(verified_q);
      std::string same;
      for (const DetectFigure& f : figures) {
        if (f.matcher == "index" && f.spec.Key() == spec.Key() && matcher != "index") {
          int both = 0;
          for (int64_t id : fig.objects_q0) both += f.objects_q0.count(id) > 0 ? 1 : 0;
          same = " (" + std::to_string(both) + " of them among the index matcher's " +
                 std::to_string(f.detections_q0) + ")";
        }
      }
      Log("detect " + matcher + " " + spec.Key() + ": " + Fmt(fig.detect_ms) + " ms (" +
          Fmt(fig.ratio(), 2) + "x SIFT), " + std::to_string(fig.detections_q0) +
          " detection(s) in query 0" + same);
      figures.push_back(fig);
    }
  }
  auto find_figure = [&](const std::string& matcher,
                         const std::string& key) -> const DetectFigure* {
    for (const DetectFigure& f : figures) {
      if (f.matcher == matcher && f.spec.Key() == key) return &f;
    }
    return nullptr;
  };
  const std::string primary = matchers.front();

  // --- The index query and RANSAC apart (--index-stats) ------------------------------------
  json index_stats = json::array();
  if (flags.index_stats) {
    IndexOptions io = base.index;
    io.seed = base.ransac.seed;
    DescriptorIndex index(io);
    std::map<std::pair<int64_t, int64_t>, const View*> views;
    for (const Object& o : largest->objects) {
      for (const View& v : o.views) {
        index.AddView(o.id, v.id, v.descriptors);
        views[{o.id, v.id}] = &v;
      }
    }
    for (size_t q = 0; q < queries.size(); ++q) {
      const FeatureSet& f = queries[q]->features;
      std::vector<double> match_t;
      std::vector<ViewMatches> candidates;
      for (int r = 0; r < flags.repeats; ++r) {
        const auto t0 = Clock::now();
        candidates = index.Match(f.descriptors, base.matching, base.min_correspondences);
        match_t.push_back(MsSince(t0));
      }
      int64_t correspondences = 0, hopeless = 0, hypotheses = 0;
      double ransac_ms = 0, ransac_hopeless_ms = 0;
      for (const ViewMatches& vm : candidates) {
        const View& v = *views.at({vm.object_id, vm.view_id});
        correspondences += static_cast<int64_t>(vm.correspondences.size());
        // Even with every correspondence an inlier, can this view reach t_c?
        const bool can_reach =
            Confidence(static_cast<int>(vm.correspondences.size()), v.num_keypoints(),
                       base.confidence.alpha, base.confidence.max_view_size) >= base.confidence.t_c;
        std::vector<cv::Point2d> vp, fp;
        for (const Correspondence& c : vm.correspondences) {
          vp.push_back(v.points_undistorted[static_cast<size_t>(c.view_index)]);
          fp.push_back(f.points[static_cast<size_t>(c.frame_index)]);
        }
        const auto t0 = Clock::now();
        const RansacReport rep =
            EstimateHomographyRansac(vp, fp, fp, CameraCalibration(), base.ransac);
        const double ms = MsSince(t0);
        ransac_ms += ms;
        if (!can_reach) {
          ++hopeless;
          ransac_hopeless_ms += ms;
        }
        if (rep.success && Confidence(rep.num_inliers, v.num_keypoints(), base.confidence.alpha,
                                      base.confidence.max_view_size) >= base.confidence.t_c) {
          ++hypotheses;
        }
      }
      index_stats.push_back({{"query", q},
                             {"frame_keypoints", f.size()},
                             {"index_match_ms", Median(match_t)},
                             {"candidate_views", candidates.size()},
                             {"correspondences", correspondences},
                             {"hopeless_candidates", hopeless},
                             {"hypotheses", hypotheses},
                             {"ransac_ms_single_thread", ransac_ms},
                             {"ransac_ms_on_hopeless", ransac_hopeless_ms}});
      Log("index stats " + largest->spec.Key() + " q" + std::to_string(q) + ": Match " +
          Fmt(Median(match_t)) + " ms, " + std::to_string(candidates.size()) +
          " candidate views (" + std::to_string(hopeless) + " cannot reach t_c), " +
          std::to_string(hypotheses) + " hypotheses, RANSAC " + Fmt(ransac_ms) +
          " ms single-threaded (" + Fmt(ransac_hopeless_ms) + " ms on hopeless views)");
    }
  }

  // --- Teach, add view, memory, load -------------------------------------------------------
  json teach_json = json::object();
  double teach_ms = std::nan(""), add_view_ms = std::nan("");
  double teach_ms_large = std::nan(""), add_view_ms_large = std::nan("");
  double teach_sift_ms = std::nan(""), teach_sift_ms_large = std::nan("");  // paired SIFT
  int64_t bytes_counted = 0, index_bytes = 0;
  double load_memory_ms = std::nan(""), load_sqlite_ms = std::nan("");
  double load_pg_ms = std::nan("");
  int64_t replicate_views = 0, replicate_db_bytes = 0;  // --replicate
  double replicate_load_ms = std::nan(""), replicate_rss_per_view = std::nan("");
  double replicate_heap_per_view = std::nan("");
  std::string sqlite_note, pg_note = "not measured (--pg URI)";
  if (!flags.detect_only) {
    // Teach and add-view on query frame 0 (so the ratio is to that frame's SIFT), a different
    // grid cell each run; into an empty engine and into the largest database.
    std::vector<int> teach_cells;  // cells of query frame 0 that hold enough keypoints
    for (int c = 0; c < kGridCols * kGridRows; ++c) {
      if (KeypointsInPolygon(queries[0]->features, CellPolygon(c)).size() >= 50) {
        teach_cells.push_back(c);
      }
    }
    if (teach_cells.empty()) Die("query frame 0 has no cell with 50 keypoints to teach");
    auto measure_teach = [&](Reacquirer* engine, const std::string& tag, double* teach_out,
                             double* add_out, double* sift_out) {
      std::vector<double> teach, add, sift;
      const std::string first_name = "teach " + tag + " 0";
      for (int r = 0; r < flags.repeats; ++r) {
        const auto t2 = Clock::now();
        OrDie(ExtractFeatures(queries[0]->image, base.features), "SIFT");
        sift.push_back(MsSince(t2));
        Frame frame;
        frame.image = queries[0]->image;
        const auto poly = CellPolygon(teach_cells[static_cast<size_t>(r) % teach_cells.size()]);
        const auto t0 = Clock::now();
        OrDie(engine->Teach(frame, poly, "teach " + tag + " " + std::to_string(r)), "Teach");
        teach.push_back(MsSince(t0));
        TeachOptions add_options;
        add_options.add_view_to_existing = true;
        const auto t1 = Clock::now();
        OrDie(engine->Teach(
                  frame, CellPolygon(teach_cells[static_cast<size_t>(r + 1) % teach_cells.size()]),
                  first_name, add_options),
              "Teach (add view)");
        add.push_back(MsSince(t1));
      }
      *teach_out = Median(teach);
      *add_out = Median(add);
      *sift_out = Median(sift);
    };
    {
      MemoryObjectStore store;
      auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), &store), "engine");
      measure_teach(engine.get(), "empty", &teach_ms, &add_view_ms, &teach_sift_ms);
    }
    {
      MemoryObjectStore store;
      OrDie(FillStore(*largest, &store), "store");
      auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), &store), "engine");
      measure_teach(engine.get(), "large", &teach_ms_large, &add_view_ms_large,
                    &teach_sift_ms_large);
    }
    // Counting: what a view holds (descriptors, observed and undistorted points, polygons), and
    // the index's own bytes over the same views.
    for (const Object& o : largest->objects) {
      for (const View& v : o.views) {
        bytes_counted +=
            static_cast<int64_t>(sizeof(View) + v.descriptors.total() +
                                 (v.points.size() + v.points_undistorted.size() + v.gesture.size() +
                                  v.teach_gesture_undistorted.size()) *
                                     sizeof(cv::Point2d) +
                                 v.camera_id.size());
      }
    }
    {
      IndexOptions io = base.index;
      DescriptorIndex index(io);
      for (const Object& o : largest->objects) {
        for (const View& v : o.views) index.AddView(o.id, v.id, v.descriptors);
      }
      index_bytes = static_cast<int64_t>(index.MemoryBytes());
    }
    // Loading the largest database (1,000 views in the full run).
    {
      MemoryObjectStore store;
      OrDie(FillStore(*largest, &store), "store");
      std::vector<double> t;
      for (int r = 0; r < std::max(3, flags.repeats); ++r) {
        const auto t0 = Clock::now();
        auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), &store), "engine");
        t.push_back(MsSince(t0));
      }
      load_memory_ms = Median(t);
    }
    if (flags.sqlite) {
      const std::string dir =
          (std::filesystem::temp_directory_path() / ("reacq-bench-" + std::to_string(getpid())))
              .string();
      std::filesystem::create_directories(dir);
      const std::string path = dir + "/bench.db";
      StatusOr<std::unique_ptr<ObjectStore>> store = OpenSqliteStore(path);
      if (store.ok()) {
        OrDie(FillStore(*largest, store->get()), "sqlite store");
        store->reset();
        std::vector<double> t;
        for (int r = 0; r < std::max(3, flags.repeats / 2); ++r) {
          const auto t0 = Clock::now();
          std::unique_ptr<ObjectStore> s = OrDie(OpenSqliteStore(path), "sqlite open");
          auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), s.get()), "engine");
          t.push_back(MsSince(t0));
        }
        load_sqlite_ms = Median(t);
      } else {
        sqlite_note = store.status().ToString();
      }
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    } else {
      sqlite_note = "skipped (--no-sqlite)";
    }
    if (flags.replicate > 0) {
      // K copies of the largest database through SQLite, one object in memory at a time, then
      // one load as a server starts: open plus Reacquirer::Create, and the RSS it adds.
      const std::string dir = (std::filesystem::temp_directory_path() /
                               ("reacq-bench-replicate-" + std::to_string(getpid())))
                                  .string();
      std::filesystem::create_directories(dir);
      const std::string path = dir + "/bench.db";
      {
        std::unique_ptr<ObjectStore> s = OrDie(OpenSqliteStore(path), "sqlite replicate");
        int64_t next_id = 1;
        for (int k = 0; k < flags.replicate; ++k) {
          for (const Object& o : largest->objects) {
            Object copy = o;
            copy.id = next_id++;
            copy.name = o.name + " #" + std::to_string(k);
            OrDie(s->InsertObject(copy), "sqlite replicate insert");
          }
        }
      }
      replicate_views = static_cast<int64_t>(flags.replicate) * largest->total_views;
      replicate_db_bytes = static_cast<int64_t>(std::filesystem::file_size(path));
      TrimHeap();
      const int64_t rss0 = ResidentBytes(), heap0 = HeapInUseBytes();
      const auto t0 = Clock::now();
      {
        std::unique_ptr<ObjectStore> s = OrDie(OpenSqliteStore(path), "sqlite open");
        auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), s.get()), "engine");
        replicate_load_ms = MsSince(t0);
        s.reset();
        TrimHeap();
        replicate_rss_per_view =
            static_cast<double>(ResidentBytes() - rss0) / static_cast<double>(replicate_views);
        replicate_heap_per_view =
            static_cast<double>(HeapInUseBytes() - heap0) / static_cast<double>(replicate_views);
      }
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
    std::string pg_uri = flags.pg_uri;
    if (pg_uri.empty()) {
      if (const char* env = std::getenv("REACQ_BENCH_PG_URI")) pg_uri = env;
    }
    if (!pg_uri.empty()) {
      // The same objects through the PostgreSQL store: opening (connect, schema check) and
      // Reacquirer::Create (LoadAll of every view's bytea, then the index), as a server starts.
      StatusOr<std::unique_ptr<ObjectStore>> store = OpenPostgresStore(pg_uri);
      if (store.ok()) {
        auto existing = (*store)->LoadAll();
        if (existing.ok() && !existing->empty()) {
          pg_note = "the PostgreSQL database is not empty: not measured";
        } else {
          OrDie(FillStore(*largest, store->get()), "postgres store");
          std::vector<double> t;
          for (int r = 0; r < std::max(3, flags.repeats / 2); ++r) {
            const auto t0 = Clock::now();
            std::unique_ptr<ObjectStore> s = OrDie(OpenPostgresStore(pg_uri), "pg open");
            auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), s.get()), "engine");
            t.push_back(MsSince(t0));
          }
          load_pg_ms = Median(t);
          pg_note.clear();
          for (const Object& o : largest->objects) (void)(*store)->DeleteObject(o.id);
        }
      } else {
        pg_note = store.status().ToString();
      }
    }
  }

  // --- Frames/s: in-process engine and reacq-server over loopback ---------------------------
  double decode_ms = std::nan(""), inprocess_fps = std::nan(""), inprocess_fps_2 = std::nan("");
  double server_fps_1 = std::nan(""), server_fps_2 = std::nan("");
  const Database* fps_db = largest;
  for (const auto& db : databases) {
    if (db->spec.Key() == flags.fps_db) fps_db = db.get();
  }
  json server_json = json::object();
  std::string server_note;
  if (!flags.detect_only && flags.server) {
    std::vector<std::string> jpegs;
    std::vector<cv::Mat> decoded;
    for (const SourceFrame* q : queries) {
      std::vector<uchar> buf;
      cv::imencode(".jpg", q->image, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
      jpegs.emplace_back(buf.begin(), buf.end());
    }
    std::vector<double> dt;
    for (int r = 0; r < flags.repeats; ++r) {
      for (const std::string& j : jpegs) {
        const auto t0 = Clock::now();
        decoded.push_back(OrDie(DecodeImage(j), "decode"));
        dt.push_back(MsSince(t0));
      }
    }
    decoded.resize(jpegs.size());
    decode_ms = Median(dt);
    MemoryObjectStore store;
    OrDie(FillStore(*fps_db, &store), "store");
    {
      auto engine = OrDie(Reacquirer::Create(OptionsFor(primary), &store), "engine");
      auto run_threads = [&](int threads) {
        std::vector<std::vector<double>> finish(static_cast<size_t>(threads));
        std::vector<std::thread> workers;
        for (int w = 0; w < threads; ++w) {
          workers.emplace_back([&, w] {
            for (int i = 0; i < flags.stream_frames; ++i) {
              Frame frame;
              frame.image = decoded[static_cast<size_t>(i + w) % decoded.size()];
              frame.camera_id = "bench-" + std::to_string(w);
              frame.timestamp_ns = 1000000000LL * (i + 1);
              OrDie(engine->Detect(frame), "Detect");
              finish[static_cast<size_t>(w)].push_back(NowMs());
            }
          });
        }
        for (auto& t : workers) t.join();
        return FpsFromFinishTimes(finish, 1);
      };
      if (flags.perf_phase == "inprocess") perf.Enable();
      inprocess_fps = run_threads(1);
      inprocess_fps_2 = run_threads(2);
      if (flags.perf_phase == "inprocess") perf.Disable();
    }
    if (flags.perf_phase == "server") perf.Enable();
    StatusOr<ServerBenchResult> srv = RunServerBench(
        OptionsFor(primary), &store, jpegs, flags.stream_frames, flags.window, 1, flags.tls);
    if (flags.perf_phase == "server") perf.Disable();
    if (srv.ok()) {
      server_json["security"] = flags.tls.enabled() ? "tls" : "plaintext";
      server_fps_1 = srv->one.fps;
      server_fps_2 = srv->two.fps;
      for (const StreamRun* run : {&srv->one, &srv->two}) {
        server_json[std::to_string(run->streams) + "_streams"] = {
            {"fps", run->fps},
            {"responses", run->responses},
            {"frames_dropped", run->frames_dropped},
            {"server_processing_ms", run->processing_ms},
            {"client_latency_ms", run->client_latency_ms}};
      }
    } else {
      server_note = srv.status().ToString();
      Log("server figures unavailable: " + server_note);
    }
  } else {
    server_note = flags.detect_only ? "skipped (--detect-only)" : "skipped (--no-server)";
  }

  // --- Report -------------------------------------------------------------------------------
  const double kb = 1000.0;
  const DetectFigure* large_fig = nullptr;
  for (const DetectFigure& f : figures) {
    if (f.matcher == primary && f.views == largest->total_views &&
        f.spec.Key() == largest->spec.Key()) {
      large_fig = &f;
    }
  }
  const double bytes_per_view =
      large_fig ? static_cast<double>(large_fig->rss_delta) / static_cast<double>(large_fig->views)
                : std::nan("");
  const double heap_per_view =
      large_fig ? static_cast<double>(large_fig->heap_delta) / static_cast<double>(large_fig->views)
                : std::nan("");
  const double heap_after_detect_per_view =
      large_fig ? static_cast<double>(large_fig->heap_after_detect_delta) /
                      static_cast<double>(large_fig->views)
                : std::nan("");
  const double counted_per_view =
      static_cast<double>(bytes_counted + index_bytes) / static_cast<double>(largest->total_views);

  table << "\nreacq-bench" << (flags.quick ? " --quick" : "") << ": frames " << kFrameWidth << "x"
        << kFrameHeight << ", " << queries.size() << " query frame(s), median of " << flags.repeats
        << ", OpenCV threads " << cv::getNumThreads() << ", " << std::thread::hardware_concurrency()
        << " CPUs, load average " << Fmt(load_average_start, 1) << " at start, "
        << Fmt(LoadAverage(), 1) << " at end; augmentation off\n";
  table << "  query frames:";
  for (size_t q = 0; q < queries.size(); ++q) {
    table << " "
          << std::filesystem::path(queries[q]->path).parent_path().parent_path().filename().string()
          << "/" << std::filesystem::path(queries[q]->path).filename().string() << " ("
          << features_per_query[q] << " kp, SIFT " << Fmt(sift_per_query[q]) << " ms)";
  }
  table << "\n\n";
  char line[256];
  std::snprintf(line, sizeof(line), "  %-34s %9s %7s %7s %9s %8s %8s %8s\n", "figure", "ms",
                "x SIFT", "x 1x1", "match ms", "load ms", "cpu ms", "cpu x");
  table << line;
  std::snprintf(line, sizeof(line), "  %-34s %9s %7s %7s %9s %8s %8s %8s\n", "SIFT extraction",
                Fmt(sift_ms).c_str(), "1.00", "", "", "", Fmt(sift_cpu_ms).c_str(), "1.00");
  table << line;
  std::snprintf(line, sizeof(line), "  %-34s %9s %7s\n", "SIFT extraction, 1 thread",
                Fmt(sift_ms_1thread).c_str(), Fmt(sift_ms_1thread / sift_ms, 2).c_str());
  table << line;
  for (const DetectFigure& f : figures) {
    const DetectFigure* one = find_figure(f.matcher, "1x1");
    const std::string name = "Detect " + f.matcher + " " + f.spec.Key() + " (" +
                             std::to_string(f.descriptors / 1000) + "k desc)";
    std::snprintf(line, sizeof(line), "  %-34s %9s %7s %7s %9s %8s %8s %8s\n", name.c_str(),
                  Fmt(f.detect_ms).c_str(), Fmt(f.ratio(), 2).c_str(),
                  one ? Fmt(f.ratio() / one->ratio(), 2).c_str() : "-", Fmt(f.match_ms).c_str(),
                  Fmt(f.load_ms).c_str(), Fmt(f.detect_cpu_ms).c_str(),
                  Fmt(f.cpu_ratio(), 2).c_str());
    table << line;
  }
  for (const DetectFigure& f : figures) {
    if (f.matcher != primary || f.spec.Key() != largest->spec.Key()) continue;
    table << "  Detect " << f.matcher << " " << f.spec.Key() << " per query frame:";
    for (size_t q = 0; q < f.per_query_ms.size(); ++q) {
      table << " q" << q << " " << Fmt(f.per_query_ms[q]) << " ms ("
            << Fmt(f.per_query_ms[q] / f.per_query_sift_ms[q], 2) << "x its SIFT)";
    }
    table << "; " << f.detections_q0 << " objects detected in q0\n";
  }
  table << "  stages, ms per frame (features / index / rematch / RANSAC / rest; views nominated, "
           "rematched, verified):\n";
  for (const DetectFigure& f : figures) {
    std::snprintf(line, sizeof(line), "    %-32s %7s %7s %7s %7s %7s   %6s %5s %5s\n",
                  (f.matcher + " " + f.spec.Key()).c_str(), Fmt(f.extract_ms).c_str(),
                  Fmt(f.index_ms).c_str(), Fmt(f.rematch_ms).c_str(), Fmt(f.verify_ms).c_str(),
                  Fmt(f.rest_ms()).c_str(), Fmt(f.shortlisted, 0).c_str(),
                  Fmt(f.rematched, 0).c_str(), Fmt(f.verified, 0).c_str());
    table << line;
  }
  for (const std::string& s : skipped) {
    std::snprintf(line, sizeof(line),
                  "  %-34s %9s  (linear in views: see --exhaustive-max-views)\n",
                  ("Detect " + s).c_str(), "skipped");
    table << line;
  }
  if (!flags.detect_only) {
    const std::string lk = largest->spec.Key();
    auto row = [&](const std::string& name, double ms, double sift) {
      std::snprintf(line, sizeof(line), "  %-34s %9s %7s\n", name.c_str(), Fmt(ms).c_str(),
                    Fmt(ms / sift, 2).c_str());
      table << line;
    };
    row("Teach, empty engine", teach_ms, teach_sift_ms);
    row("Add view, empty engine", add_view_ms, teach_sift_ms);
    row("Teach, into " + lk, teach_ms_large, teach_sift_ms_large);
    row("Add view, into " + lk, add_view_ms_large, teach_sift_ms_large);
    table << "\n  memory per view (" << largest->total_views << " views, "
          << Fmt(static_cast<double>(largest->total_keypoints) /
                     static_cast<double>(largest->total_views),
                 0)
          << " keypoints each): RSS delta " << Fmt(bytes_per_view / kb) << " KB, heap delta "
          << Fmt(heap_per_view / kb) << " KB (" << Fmt(heap_after_detect_per_view / kb)
          << " KB after the first Detect), counted " << Fmt(counted_per_view / kb) << " KB (view "
          << Fmt(static_cast<double>(bytes_counted) / largest->total_views / kb) << " + index "
          << Fmt(static_cast<double>(index_bytes) / largest->total_views / kb) << ")\n";
    table << "  load " << largest->total_views << " views: memory store " << Fmt(load_memory_ms)
          << " ms, SQLite store "
          << (std::isfinite(load_sqlite_ms) ? Fmt(load_sqlite_ms) + " ms" : sqlite_note)
          << ", PostgreSQL store "
          << (std::isfinite(load_pg_ms) ? Fmt(load_pg_ms) + " ms" : pg_note) << "\n";
    if (replicate_views > 0) {
      table << "  --replicate " << flags.replicate << ": " << replicate_views
            << " views from SQLite (" << Fmt(static_cast<double>(replicate_db_bytes) / 1e6, 0)
            << " MB file) load in " << Fmt(replicate_load_ms) << " ms, RSS delta "
            << Fmt(replicate_rss_per_view / kb) << " KB per view (heap "
            << Fmt(replicate_heap_per_view / kb) << " KB)\n";
    }
  }
  if (!flags.detect_only && flags.server) {
    table << "  frames/s on " << fps_db->spec.Key() << " (" << flags.stream_frames
          << " frames per stream, JPEG decode " << Fmt(decode_ms) << " ms): in-process "
          << Fmt(inprocess_fps, 2) << " (2 threads " << Fmt(inprocess_fps_2, 2) << "), server "
          << (std::isfinite(server_fps_1)
                  ? Fmt(server_fps_1, 2) + " on 1 stream, " + Fmt(server_fps_2, 2) + " on 2"
                  : server_note)
          << "\n";
  }

  // Targets of issue 6 (ratios from this run).
  json targets = json::array();
  auto target = [&](const std::string& name, double value, double limit, bool at_most) {
    const bool known = std::isfinite(value);
    const bool met = known && (at_most ? value <= limit : value >= limit);
    targets.push_back({{"target", name},
                       {"value", known ? json(value) : json(nullptr)},
                       {"limit", limit},
                       {"met", known ? json(met) : json(nullptr)}});
    std::snprintf(line, sizeof(line), "  %-44s %9s %s %-7s %s\n", name.c_str(),
                  Fmt(value, 2).c_str(), at_most ? "<=" : ">=", Fmt(limit, 2).c_str(),
                  known ? (met ? "met" : "NOT MET") : "not measured");
    table << line;
  };
  const DetectFigure* f100 = find_figure(primary, "100x10");
  const DetectFigure* f1 = find_figure(primary, "1x1");
  const DetectFigure* f1000 = find_figure(primary, "1000x10");
  table << "\n  targets (issues 6 and 33)\n";
  target("Detect 1000x10 / SIFT", f1000 ? f1000->ratio() : std::nan(""), 1.5, true);
  target("Detect 100x10 / SIFT", f100 ? f100->ratio() : std::nan(""), 1.15, true);
  target("Detect 100x10 / Detect 1x1 (each / its SIFT)",
         f100 && f1 ? f100->ratio() / f1->ratio() : std::nan(""), 1.2, true);
  target("server fps 1 stream / in-process fps", server_fps_1 / inprocess_fps, 0.85, false);
  target("server fps 2 streams / 1 stream", server_fps_2 / server_fps_1, 1.6, false);
  target("KB per view (RSS delta, 1 KB = 1000 B)", bytes_per_view / kb, 80.0, true);
  // Load of the largest database: issue 6's 2 s for 1,000 views, issue 33's 2 s for the 10,000
  // views of 1000x10; smaller databases are not judged.
  const int load_views = largest->total_views;
  const double load_limit = 2.0;
  const std::string load_label = "load " + std::to_string(load_views) + " views";
  target(load_label + " (memory store), s",
         load_views >= 1000 ? load_memory_ms / 1000.0 : std::nan(""), load_limit, true);
  target(load_label + " (SQLite store), s",
         load_views >= 1000 ? load_sqlite_ms / 1000.0 : std::nan(""), load_limit, true);
  table << "  (run took " << Fmt(MsSince(run_start) / 1000.0) << " s)\n";

  if (flags.json) {
    auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
    json j;
    j["quick"] = flags.quick;
    j["frame_size"] = {kFrameWidth, kFrameHeight};
    j["repeats"] = flags.repeats;
    j["opencv_threads"] = cv::getNumThreads();
    j["cpus"] = std::thread::hardware_concurrency();
    j["matcher"] = primary;
    json qj = json::array();
    for (size_t q = 0; q < queries.size(); ++q) {
      qj.push_back({{"path", queries[q]->path},
                    {"keypoints", features_per_query[q]},
                    {"sift_ms", sift_per_query[q]}});
    }
    j["query_frames"] = qj;
    j["sift_ms"] = sift_ms;
    j["sift_ms_1thread"] = num(sift_ms_1thread);
    j["sift_cpu_ms"] = sift_cpu_ms;
    json detect = json::object(), by_matcher = json::object();
    for (const DetectFigure& f : figures) {
      if (f.matcher == primary) detect[f.spec.Key()] = f.detect_ms;
      by_matcher[f.matcher][f.spec.Key()] = {
          {"detect_ms", f.detect_ms},
          {"ratio_to_sift", f.ratio()},
          {"sift_ms_paired", f.sift_ms},
          {"per_query_sift_ms", f.per_query_sift_ms},
          {"detect_cpu_ms", f.detect_cpu_ms},
          {"per_query_ms", f.per_query_ms},
          {"cpu_ratio_to_sift", f.cpu_ratio()},
          {"extract_ms", f.extract_ms},
          {"match_ms", f.match_ms},
          {"stages_ms",
           {{"features", f.extract_ms},
            {"index_query", f.index_ms},
            {"rematch", f.rematch_ms},
            {"ransac", f.verify_ms},
            {"rest", f.rest_ms()}}},
          {"views_per_frame",
           {{"nominated", f.shortlisted}, {"rematched", f.rematched}, {"verified", f.verified}}},
          {"views", f.views},
          {"descriptors", f.descriptors},
          {"keypoints_per_view", f.keypoints_per_view},
          {"load_ms", f.load_ms},
          {"detections_query0", f.detections_q0},
          {"rss_delta_bytes", f.rss_delta},
          {"heap_delta_bytes", f.heap_delta}};
    }
    j["detect_ms"] = detect;
    j["detect"] = by_matcher;
    j["skipped"] = skipped;
    j["teach_ms"] = num(teach_ms);
    j["add_view_ms"] = num(add_view_ms);
    j["teach_ms_large_db"] = num(teach_ms_large);
    j["add_view_ms_large_db"] = num(add_view_ms_large);
    j["teach_sift_ms_paired"] = {num(teach_sift_ms), num(teach_sift_ms_large)};
    j["largest_db"] = largest->spec.Key();
    j["largest_db_sources"] = largest->sources;
    j["bytes_per_view"] = num(bytes_per_view);
    j["heap_bytes_per_view"] = num(heap_per_view);
    j["heap_bytes_per_view_after_detect"] = num(heap_after_detect_per_view);
    j["counted_bytes_per_view"] = flags.detect_only ? json(nullptr) : num(counted_per_view);
    j["load_ms"] = {{"views", largest->total_views},
                    {"memory_store", num(load_memory_ms)},
                    {"sqlite_store", num(load_sqlite_ms)},
                    {"postgres_store", num(load_pg_ms)}};
    if (replicate_views > 0) {
      j["replicate"] = {{"copies", flags.replicate},
                        {"views", replicate_views},
                        {"sqlite_file_bytes", replicate_db_bytes},
                        {"load_ms", num(replicate_load_ms)},
                        {"rss_bytes_per_view", num(replicate_rss_per_view)},
                        {"heap_bytes_per_view", num(replicate_heap_per_view)}};
    }
    j["fps_db"] = fps_db->spec.Key();
    j["jpeg_decode_ms"] = num(decode_ms);
    j["inprocess_fps"] = num(inprocess_fps);
    j["inprocess_fps_2threads"] = num(inprocess_fps_2);
    j["server_fps_1"] = num(server_fps_1);
    j["server_fps_2"] = num(server_fps_2);
    j["server"] = server_json;
    if (!server_note.empty()) j["server_note"] = server_note;
    if (!sqlite_note.empty()) j["sqlite_note"] = sqlite_note;
    if (!pg_note.empty()) j["postgres_note"] = pg_note;
    j["targets"] = targets;
    if (flags.index_stats) j["index_stats"] = index_stats;
    j["run_s"] = MsSince(run_start) / 1000.0;
    j["load_average"] = {num(load_average_start), num(LoadAverage())};
    std::cout << j.dump(2) << std::endl;
  }
  return 0;
}

}  // namespace reacq::bench

int main(int argc, char** argv) {
  // --soak MINUTES: sustained load through a real reacq-server (bench_soak.cc, its own flags).
  if (reacq::bench::WantsSoak(argc, argv)) return reacq::bench::SoakMain(argc, argv);
  // --store-fps: Detect throughput with each object store in the path (bench_store.cc).
  if (reacq::bench::WantsStoreFps(argc, argv)) return reacq::bench::StoreFpsMain(argc, argv);
  return reacq::bench::Main(argc, argv);
}
