// reacq-eval: runs methods on real sequences and scores them (issue 3). See HelpText() and
// tests/eval/README.md.
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <opencv2/core/utility.hpp>
#include <sstream>
#include <thread>

#include "core/common/allocator.h"
#include "tests/eval/flags.h"
#include "tests/eval/report.h"
#include "tests/eval/run.h"
#include "tests/eval/sequence.h"
#include "tests/eval/site.h"
#include "tests/eval/summary.h"

namespace reacq::eval {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_cancel{false};

void OnSignal(int) {
  if (g_cancel.exchange(true)) std::_Exit(130);  // a second Ctrl-C: leave now
}

struct Task {
  const Sequence* sequence = nullptr;
  const MethodSpec* method = nullptr;
  int stride = 1;
  int frames = 0;
  double cost = 0;  // for scheduling: the longest runs first
  bool revisit = false;  // followed by its revisit pass
  bool site = false;     // the site protocol over every sequence (sequence unused)
};

std::string Duration(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--";
  const int total = static_cast<int>(s + 0.5);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof(buf), "%d:%02d:%02d", total / 3600, total / 60 % 60, total % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%02d:%02d", total / 60, total % 60);
  }
  return buf;
}

// Frames done / total, frames/s and ETA on stderr: a redrawn bar on a terminal, else one line
// per finished run.
class Progress {
 public:
  Progress(int64_t total, int num_tasks, bool enabled)
      : total_(total),
        num_tasks_(num_tasks),
        enabled_(enabled),
        tty_(enabled && isatty(STDERR_FILENO)),
        start_(Clock::now()) {
    if (tty_) thread_ = std::thread([this] { Loop(); });
  }
  ~Progress() { Stop(); }

  void Frame() { done_.fetch_add(1, std::memory_order_relaxed); }
  // A line of its own (e.g. the site database being built), above the bar.
  void Line(const std::string& line) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!enabled_) return;
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "%s\n", line.c_str());
    if (tty_) Draw();
  }
  void Started(const std::string& what) {
    std::lock_guard<std::mutex> lock(mutex_);
    running_.push_back(what);
  }
  // Ends a task (removed from the bar's list, counted).
  void Done(const std::string& what) {
    std::lock_guard<std::mutex> lock(mutex_);
    running_.erase(std::remove(running_.begin(), running_.end(), what), running_.end());
    ++finished_;
  }
  void Finished(const std::string& what, const SequenceRun& run) {
    Done(what);
    Report(what, run);
  }
  // The result line of a run.
  void Report(const std::string& what, const SequenceRun& run) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!enabled_) return;
    const Rates r = ComputeRates(run.counts);
    char line[512];
    std::snprintf(
        line, sizeof(line),
        "[%d/%d] %s: %zu frames in %.1f s (%.1f ms/frame, cpu %.1f)  P %s  R %s  F1 %s%s%s",
        finished_, num_tasks_, what.c_str(), run.frames.size(), run.wall_s, run.ms_per_frame(),
        run.cpu_ms_per_frame(), Fmt(r.precision).c_str(), Fmt(r.recall).c_str(), Fmt(r.f1).c_str(),
        run.teach_error.empty() ? "" : "  [teach failed]", run.errors.empty() ? "" : "  [errors]");
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "%s\n", line);
    if (tty_) Draw();
  }
  void Stop() {
    if (stopped_.exchange(true)) return;
    if (thread_.joinable()) thread_.join();
    if (tty_) {
      std::lock_guard<std::mutex> lock(mutex_);
      std::fprintf(stderr, "\r\033[K");
      std::fflush(stderr);
    }
  }

 private:
  static std::string Fmt(double v) {
    if (!std::isfinite(v)) return "-";
    char buf[16];
    std::snprintf(buf, sizeof(buf), "%.3f", v);
    return buf;
  }

  void Loop() {
    while (!stopped_) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        Draw();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  }

  // Caller holds mutex_.
  void Draw() {
    const int64_t done = done_.load();
    const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0;
    const double eta = rate > 0 ? (total_ - done) / rate : -1;
    winsize ws{};
    int cols = 100;
    if (ioctl(STDERR_FILENO, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 20) cols = ws.ws_col;
    const int bar = 24;
    const int filled = total_ > 0 ? static_cast<int>(bar * done / total_) : bar;
    std::string s = "[" + std::string(filled, '#') + std::string(bar - filled, '.') + "] ";
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%lld/%lld frames  %.1f f/s  ETA %s  ",
                  static_cast<long long>(done), static_cast<long long>(total_), rate,
                  Duration(eta).c_str());
    s += buf;
    for (size_t i = 0; i < running_.size(); ++i) s += (i ? ", " : "") + running_[i];
    if (static_cast<int>(s.size()) > cols - 1) s = s.substr(0, cols - 2) + "~";
    std::fprintf(stderr, "\r\033[K%s", s.c_str());
    std::fflush(stderr);
  }

  const int64_t total_;
  const int num_tasks_;
  const bool enabled_, tty_;
  const Clock::time_point start_;
  std::atomic<int64_t> done_{0};
  std::atomic<bool> stopped_{false};
  std::mutex mutex_;
  std::vector<std::string> running_;
  int finished_ = 0;
  std::thread thread_;
};

int Main(int argc, char** argv) {
  std::vector<std::string> args(argv, argv + argc);
  auto parsed = ParseFlags(args);
  if (!parsed.ok()) {
    // A malformed command line is a usage error (2), as for every program; an unavailable
    // method (FAILED_PRECONDITION) is not the user's typing but this build: 1.
    std::cerr << "reacq-eval: " << parsed.status().message() << " (reacq-eval --help)\n";
    return parsed.status().code() == StatusCode::kInvalidArgument ? 2 : 1;
  }
  EvalConfig config = std::move(parsed).value();
  if (config.help) {
    std::cout << HelpText();
    return 0;
  }

  spdlog::set_level(spdlog::level::from_str(config.log_level));

  // Load and validate every sequence before running anything.
  auto dirs = ExpandSequenceDirs(config.sequence_dirs);
  if (!dirs.ok()) {
    std::cerr << "reacq-eval: " << dirs.status().message() << "\n";
    return 1;
  }
  std::vector<Sequence> sequences;
  for (const std::string& dir : *dirs) {
    auto seq = LoadSequence(dir);
    if (!seq.ok()) {
      std::cerr << "reacq-eval: " << seq.status().message() << "\n";
      return 1;
    }
    for (const Sequence& other : sequences) {
      if (other.name == seq->name) {
        std::cerr << "reacq-eval: two sequences are named " << seq->name << " (" << other.dir
                  << ", " << seq->dir << "): their outputs would collide\n";
        return 1;
      }
    }
    sequences.push_back(std::move(seq).value());
  }
  // The runs' sequences: each loaded one and its robustness variants (--tre, --reverse, --sre),
  // then each resized one (--scale) and its variants.
  std::vector<Sequence> played = sequences;
  for (double factor : config.scales) {
    for (const Sequence& s : sequences) played.push_back(ScaledSequence(s, factor));
  }
  std::vector<Sequence> variants;
  for (const Sequence& s : played) {
    cv::Size size;
    if (config.sre) {
      auto image = ReadFrame(s, s.teach_frame);
      if (image.ok()) size = image->size();
    }
    for (Sequence& v : ProtocolVariants(s, config.tre, config.reverse, config.sre, size)) {
      variants.push_back(std::move(v));
    }
  }
  SiteOptions site_options;
  if (config.site) {
    site_options.distractors = config.distractors;
    site_options.seed = config.distractor_seed;
    std::vector<std::string> pool = config.distractor_pool;
    if (pool.empty() && config.distractors > 0) {
      const std::string dir = DefaultDistractorPool();
      if (dir.empty()) {
        std::cerr << "reacq-eval: --site needs distractor images: --distractor-pool PATH..., or "
                     "Debian's opencv-doc samples (scripts/install-deps.sh --site-pool)\n";
        return 1;
      }
      pool.push_back(dir);
    }
    auto images = ExpandDistractorPool(pool, sequences);
    if (!images.ok()) {
      std::cerr << "reacq-eval: " << images.status().message() << "\n";
      return 1;
    }
    site_options.pool_images = std::move(images).value();
  }
  if (!config.check_file.empty() && !fs::exists(config.check_file)) {
    std::cerr << "reacq-eval: --check: thresholds file " << config.check_file
              << " does not exist\n";
    return 1;
  }

  std::error_code ec;
  for (const MethodSpec& m : config.methods) {
    if (config.revisit && m.is_engine()) {
      for (int stride : config.strides) {
        fs::create_directories(RunDir(config, RevisitLabel(m.label, stride), 10), ec);
      }
    }
    if (config.site && m.is_engine()) {
      for (int stride : config.strides) {
        fs::create_directories(RunDir(config, SiteLabel(m.label), stride), ec);
      }
    }
    for (int stride : config.strides) {
      const std::string dir = RunDir(config, m.label, stride);
      fs::create_directories(dir, ec);
      if (!fs::is_directory(dir)) {
        std::cerr << "reacq-eval: cannot create the output folder " << dir << "\n";
        return 1;
      }
    }
  }

  std::vector<Task> tasks;
  int64_t total_frames = 0;
  std::map<const Sequence*, double> pixels;
  for (const std::vector<Sequence>* list : {&sequences, &variants}) {
    for (const Sequence& s : *list) {
      auto image = ReadFrame(s, s.teach_frame);
      pixels[&s] = image.ok() ? static_cast<double>(image->total()) : 1e5;
    }
  }
  for (const MethodSpec& m : config.methods) {
    for (int stride : config.strides) {
      for (const Sequence& s : variants) {
        Task t;
        t.sequence = &s;
        t.method = &m;
        t.stride = stride;
        t.frames = static_cast<int>(EvaluatedFrames(s, stride, config.max_frames).size());
        t.revisit = config.revisit && m.is_engine();
        if (t.revisit) t.frames += static_cast<int>(EvaluatedFrames(s, 10, config.max_frames).size());
        t.cost = t.frames * pixels[&s] * (m.is_engine() || m.kind == "sv-sift" ? 4.0 : 1.0);
        total_frames += t.frames;
        tasks.push_back(t);
      }
    }
  }
  if (config.site) {
    for (const MethodSpec& m : config.methods) {
      if (!m.is_engine()) continue;
      for (int stride : config.strides) {
        Task t;
        t.method = &m;
        t.stride = stride;
        t.site = true;
        for (const Sequence& s : sequences) {
          const int n = static_cast<int>(EvaluatedFrames(s, stride, config.max_frames).size());
          t.frames += n;
          t.cost += n * pixels[&s] * 8.0;  // a database of many objects: the longest runs
        }
        total_frames += t.frames;
        tasks.push_back(t);
      }
    }
  }
  std::vector<size_t> order(tasks.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return tasks[a].cost > tasks[b].cost; });

  // With parallel runs, OpenCV's own worker threads would only oversubscribe the cores.
  if (config.jobs > 1) cv::setNumThreads(1);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);

  const auto start = Clock::now();
  std::vector<SequenceRun> results(tasks.size());
  std::vector<SequenceRun> revisits(tasks.size());
  std::vector<SiteRun> sites(tasks.size());
  std::vector<std::string> write_errors(tasks.size());
  {
    Progress progress(total_frames, static_cast<int>(tasks.size()), config.progress);
    std::atomic<size_t> next{0};
    auto worker = [&] {
      for (;;) {
        const size_t k = next.fetch_add(1);
        if (k >= order.size()) return;
        const Task& t = tasks[order[k]];
        if (t.site) {
          const std::string what = SiteLabel(t.method->label) + " s" + std::to_string(t.stride);
          progress.Started(what);
          SiteRun& site = sites[order[k]];
          site = RunSite(
              sequences, *t.method, t.stride, config.max_frames, site_options,
              [&] { progress.Frame(); }, [&](const std::string& line) { progress.Line(line); },
              &g_cancel);
          for (size_t i = 0; i < site.runs.size(); ++i) {
            const SequenceRun& run = site.runs[i];
            const std::string base = RunDir(config, run.method, run.stride) + "/" + run.sequence;
            Status st = WriteDetectionsCsv(run, base + ".detections.csv");
            if (st.ok()) st = WriteFramesCsv(run, sequences[i], base + ".frames.csv");
            if (st.ok()) st = WriteCrossCsv(run, sequences[i], base + ".cross.csv");
            if (!st.ok()) write_errors[order[k]] = st.message();
            progress.Report(what + " " + run.sequence, run);
          }
          if (!site.error.empty()) progress.Line("error: " + what + ": " + site.error);
          progress.Done(what);
          continue;
        }
        const std::string what =
            t.method->label + " s" + std::to_string(t.stride) + " " + t.sequence->name;
        progress.Started(what);
        results[order[k]] = RunSequence(
            *t.sequence, *t.method, t.stride, config.max_frames, [&] { progress.Frame(); },
            &g_cancel, t.revisit ? &revisits[order[k]] : nullptr);
        // The run's CSVs are written as soon as it ends: inspectable during a long run, and
        // kept if a later run crashes.
        for (const SequenceRun* written : {&results[order[k]], &revisits[order[k]]}) {
          if (written->method.empty()) continue;
          const std::string base =
              RunDir(config, written->method, written->stride) + "/" + written->sequence;
          Status s = WriteDetectionsCsv(*written, base + ".detections.csv");
          if (s.ok()) s = WriteFramesCsv(*written, *t.sequence, base + ".frames.csv");
          if (!s.ok()) write_errors[order[k]] = s.message();
        }
        const SequenceRun& run = results[order[k]];
        progress.Finished(what, run);
      }
    };
    std::vector<std::thread> threads;
    const int jobs = std::min<int>(config.jobs, static_cast<int>(tasks.size()));
    for (int j = 1; j < jobs; ++j) threads.emplace_back(worker);
    worker();
    for (std::thread& t : threads) t.join();
    progress.Stop();
  }
  const double wall_s = std::chrono::duration<double>(Clock::now() - start).count();

  // Outputs.
  int exit_code = 0;
  for (const std::string& e : write_errors) {
    if (e.empty()) continue;
    std::cerr << "reacq-eval: " << e << "\n";
    exit_code = 1;
  }
  // The revisit passes are runs of their own (method RevisitLabel, stride 10) in every output.
  EvalConfig out_config = config;
  if (config.revisit) {
    for (const MethodSpec& m : config.methods) {
      if (!m.is_engine()) continue;
      for (int stride : config.strides) {
        MethodSpec r = m;
        r.label = RevisitLabel(m.label, stride);
        out_config.methods.push_back(r);
      }
    }
    if (std::find(out_config.strides.begin(), out_config.strides.end(), 10) ==
        out_config.strides.end()) {
      out_config.strides.push_back(10);
    }
    for (SequenceRun& r : revisits) {
      if (!r.method.empty()) results.push_back(std::move(r));
    }
  }
  if (config.site) {
    for (const MethodSpec& m : config.methods) {
      if (!m.is_engine()) continue;
      MethodSpec r = m;
      r.label = SiteLabel(m.label);
      out_config.methods.push_back(r);
    }
  }
  std::vector<SiteSummary> site_summaries;
  for (size_t k = 0; k < tasks.size(); ++k) {
    if (!tasks[k].site) continue;
    SiteRun& site = sites[k];
    site_summaries.push_back({SiteLabel(tasks[k].method->label), tasks[k].stride, site.stats,
                              site.error});
    if (!site.error.empty()) exit_code = 1;
    for (SequenceRun& r : site.runs) results.push_back(std::move(r));
  }
  const std::vector<RunGroup> groups = GroupRuns(out_config, results);
  nlohmann::json summary = BuildSummary(out_config, groups, wall_s);
  if (config.site) AddSiteSummary(config, site_summaries, &summary);
  if (config.tre > 1 || config.reverse || config.sre) {
    summary["robustness"] = RobustnessJson(Robustness(groups));
  }
  {
    const std::string path = config.out_dir + "/summary.json";
    std::ofstream out(path);
    out << summary.dump(1) << "\n";
    if (!out) {
      std::cerr << "reacq-eval: cannot write " << path << "\n";
      exit_code = 1;
    }
  }
  PrintTable(groups, std::cout);
  if (config.tre > 1 || config.reverse || config.sre) PrintRobustnessTable(groups, std::cout);
  std::string site_table;
  if (config.site) {
    std::ostringstream text;
    PrintSiteTable(site_summaries, groups, text);
    site_table = text.str();
    std::cout << site_table;
  }
  if (config.write_report) {
    const std::string path = config.out_dir + "/report.html";
    const Status s = WriteReport(path, out_config, groups, variants, wall_s, site_table);
    if (!s.ok()) {
      std::cerr << "reacq-eval: " << s.message() << "\n";
      exit_code = 1;
    }
  }
  std::cout << "\nwall time " << Duration(wall_s) << " (" << wall_s << " s), " << total_frames
            << " frames, " << config.jobs << " job(s); outputs in " << config.out_dir << "/ ("
            << (config.write_report ? "report.html, " : "") << "summary.json, detections)\n";

  // Problems, listed last so that they are seen.
  for (const SequenceRun& run : results) {
    const std::string what =
        run.method + " stride " + std::to_string(run.stride) + " " + run.sequence;
    if (!run.teach_error.empty()) {
      std::cerr << "warning: " << what << ": teach failed (" << run.teach_error
                << "); scored with no detections\n";
    }
    for (const std::string& e : run.errors) std::cerr << "error: " << what << ": " << e << "\n";
    if (!run.errors.empty() || run.detect_errors > 0 || run.aborted) exit_code = 1;
  }
  if (g_cancel) {
    std::cerr << "reacq-eval: interrupted; the outputs hold the frames done so far\n";
    return 130;
  }

  if (!config.check_file.empty()) {
    auto check = CheckThresholds(summary, config.check_file, config.check_set);
    if (!check.ok()) {
      std::cerr << "reacq-eval: " << check.status().message() << "\n";
      return 1;
    }
    std::cout << "\nthresholds (" << config.check_file << "):\n";
    for (const std::string& line : check->lines) std::cout << "  " << line << "\n";
    if (!check->passed) {
      std::cout << "FAILED: a precision or recall fell below its threshold\n";
      if (exit_code == 0) exit_code = 3;
    } else {
      std::cout << "all thresholds met\n";
    }
  }
  return exit_code;
}

}  // namespace
}  // namespace reacq::eval

int main(int argc, char** argv) {
  reacq::ConfigureAllocatorForFrames();  // as reacq-server does: the same per-frame cost
  return reacq::eval::Main(argc, argv);
}
