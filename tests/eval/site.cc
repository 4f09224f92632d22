#include "tests/eval/site.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>

#include <spdlog/spdlog.h>

#include "core/engine/reacquirer.h"

namespace reacq::eval {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

bool IsImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png";
}

std::string Canonical(const std::string& path) {
  std::error_code ec;
  const fs::path p = fs::weakly_canonical(path, ec);
  return ec ? path : p.string();
}

Polygon ToPolygon(const std::vector<Point>& points) {
  Polygon out;
  for (const Point& p : points) out.emplace_back(p.x, p.y);
  return out;
}

// The objects of the listed sequences taught into `engine` on their teach frames, each as its own
// camera; returns the object id per sequence (0 where the teach was refused, with the reason).
std::vector<int64_t> TeachSequences(Reacquirer* engine, const std::vector<Sequence>& sequences,
                                    std::vector<std::string>* errors) {
  std::vector<int64_t> ids(sequences.size(), 0);
  errors->assign(sequences.size(), "");
  for (size_t i = 0; i < sequences.size(); ++i) {
    const Sequence& s = sequences[i];
    auto image = ReadFrame(s, s.teach_frame);
    if (!image.ok()) {
      (*errors)[i] = image.status().ToString();
      continue;
    }
    Frame frame;
    frame.image = *image;
    frame.camera_id = s.name;
    frame.timestamp_ns = NominalTimestampNs(s.teach_frame);
    auto taught = engine->Teach(frame, ToPolygon(s.teach_polygon), s.name);
    if (!taught.ok()) {
      (*errors)[i] = taught.status().ToString();
      continue;
    }
    ids[i] = taught->object_id;
  }
  return ids;
}

}  // namespace

std::string SiteLabel(const std::string& method_label) { return method_label + "@site"; }

std::string DefaultDistractorPool() {
  const std::string dir = "/usr/share/doc/opencv-doc/examples/data";
  std::error_code ec;
  return fs::is_directory(dir, ec) ? dir : std::string();
}

StatusOr<std::vector<std::string>> ExpandDistractorPool(const std::vector<std::string>& entries,
                                                        const std::vector<Sequence>& streamed) {
  std::set<std::string> streamed_dirs;
  for (const Sequence& s : streamed) streamed_dirs.insert(Canonical(s.dir));
  std::vector<std::string> out;
  std::error_code ec;
  for (const std::string& entry : entries) {
    if (!fs::exists(entry, ec)) {
      return NotFound("--distractor-pool: " + entry + " does not exist");
    }
    if (fs::is_regular_file(entry, ec)) {
      if (!IsImageFile(entry)) {
        return InvalidArgument("--distractor-pool: " + entry + " is not a .jpg or .png image");
      }
      out.push_back(entry);
      continue;
    }
    if (fs::exists(fs::path(entry) / "teach.txt", ec) && fs::is_directory(fs::path(entry) / "frames", ec)) {
      if (streamed_dirs.count(Canonical(entry))) {
        return InvalidArgument("--distractor-pool: " + entry +
                               " is also streamed: distractors must come from scenes that are "
                               "never streamed (their detections would be true ones)");
      }
      auto seq = LoadSequence(entry);
      if (!seq.ok()) return seq.status();
      for (int f = 1; f <= seq->num_frames(); f += 10) out.push_back(seq->frame_paths[f - 1]);
      continue;
    }
    std::vector<std::string> files;
    for (auto it = fs::recursive_directory_iterator(entry, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      if (it->is_regular_file(ec) && IsImageFile(it->path())) files.push_back(it->path().string());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      return NotFound("--distractor-pool: " + entry + " holds no .jpg or .png image");
    }
    for (const std::string& f : files) {
      for (const std::string& d : streamed_dirs) {
        if (Canonical(f).rfind(d + "/", 0) == 0) {
          return InvalidArgument("--distractor-pool: " + f + " belongs to the streamed sequence " +
                                 d);
        }
      }
    }
    out.insert(out.end(), files.begin(), files.end());
  }
  return out;
}

SiteRun RunSite(const std::vector<Sequence>& sequences, const MethodSpec& method, int stride,
                int max_frames, const SiteOptions& options, const std::function<void()>& on_frame,
                const std::function<void(const std::string&)>& on_status,
                const std::atomic<bool>* cancel) {
  const auto start = Clock::now();
  SiteRun site;
  auto status = [&](const std::string& line) {
    if (on_status) on_status(method.label + " s" + std::to_string(stride) + ": " + line);
  };
  cv::theRNG() = cv::RNG();
  auto created = Reacquirer::Create(method.engine);
  if (!created.ok()) {
    site.error = created.status().ToString();
    return site;
  }
  std::unique_ptr<Reacquirer> engine = std::move(created).value();
  std::vector<std::string> teach_errors;
  const std::vector<int64_t> ids = TeachSequences(engine.get(), sequences, &teach_errors);
  for (int64_t id : ids) site.stats.sequence_objects += id != 0;

  if (options.distractors > 0) {
    // Pool images that show one of the sequences' objects are the same scene: left out. The
    // check runs on a separate engine (no augmentation, no tracks) so that it changes nothing.
    EngineOptions probe_options = method.engine;
    probe_options.augmentation.enabled = false;
    probe_options.track.enabled = false;
    std::vector<std::string> pool;
    auto probe = Reacquirer::Create(probe_options);
    if (!probe.ok()) {
      site.error = probe.status().ToString();
      return site;
    }
    std::vector<std::string> ignored;
    TeachSequences(probe->get(), sequences, &ignored);
    for (size_t i = 0; i < options.pool_images.size(); ++i) {
      const std::string& path = options.pool_images[i];
      cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
      if (image.empty()) continue;
      Frame frame;
      frame.image = image;
      frame.camera_id = "pool-" + std::to_string(i);
      auto found = (*probe)->Detect(frame);
      if (found.ok() && !found->detections.empty()) {
        site.stats.excluded_pool_images.push_back(path);
      } else {
        pool.push_back(path);
      }
    }
    site.stats.pool_images = static_cast<int>(pool.size());
    if (pool.empty()) {
      site.error = "the distractor pool holds no usable image (" +
                   std::to_string(options.pool_images.size()) + " given, " +
                   std::to_string(site.stats.excluded_pool_images.size()) +
                   " left out as showing a streamed object)";
      return site;
    }

    // Distractors: random rectangles of random pool images, reproducible from the seed. A
    // rectangle the engine refuses (too few keypoints) is drawn again.
    std::mt19937_64 rng(options.seed);
    std::map<size_t, cv::Mat> cache;  // decoded pool images (the pool is small; bounded below)
    const int max_draws = 40 * options.distractors + 100;
    int64_t t = 0;
    auto last_status = Clock::now();
    while (site.stats.distractors < options.distractors && site.stats.distractor_draws < max_draws) {
      if (cancel && cancel->load()) {
        site.error = "cancelled";
        return site;
      }
      ++site.stats.distractor_draws;
      const size_t k = static_cast<size_t>(rng() % pool.size());
      auto it = cache.find(k);
      if (it == cache.end()) {
        if (cache.size() > 256) cache.erase(cache.begin());
        it = cache.emplace(k, cv::imread(pool[k], cv::IMREAD_COLOR)).first;
      }
      const cv::Mat& image = it->second;
      if (image.cols < 64 || image.rows < 64) continue;
      std::uniform_real_distribution<double> side(0.2, 0.45), unit(0.0, 1.0);
      const double w = std::max(40.0, side(rng) * image.cols);
      const double h = std::max(40.0, side(rng) * image.rows);
      const double x = unit(rng) * (image.cols - w);
      const double y = unit(rng) * (image.rows - h);
      Frame frame;
      frame.image = image;
      frame.camera_id = "site-distractors";
      frame.timestamp_ns = (t += 10'000'000'000LL);  // 10 s apart: no track joins two teaches
      char name[64];
      std::snprintf(name, sizeof(name), "distractor-%05d", site.stats.distractors + 1);
      auto taught = engine->Teach(frame, {{x, y}, {x + w, y}, {x + w, y + h}, {x, y + h}}, name);
      if (!taught.ok()) continue;
      spdlog::debug("site: {} cut from {} at x {:.0f} y {:.0f} w {:.0f} h {:.0f} ({} keypoints)",
                    name, pool[k], x, y, w, h, taught->num_keypoints);
      ++site.stats.distractors;
      if (std::chrono::duration<double>(Clock::now() - last_status).count() > 2.0 ||
          site.stats.distractors == options.distractors) {
        last_status = Clock::now();
        status("distractors taught " + std::to_string(site.stats.distractors) + "/" +
               std::to_string(options.distractors));
      }
    }
    if (site.stats.distractors < options.distractors) {
      site.error = "only " + std::to_string(site.stats.distractors) + " of " +
                   std::to_string(options.distractors) + " distractors could be cut from " +
                   std::to_string(pool.size()) + " pool images in " +
                   std::to_string(site.stats.distractor_draws) +
                   " draws: give a larger --distractor-pool";
      return site;
    }
  }
  site.stats.objects = engine->num_objects();
  site.stats.views_at_start = engine->num_views();
  site.stats.keypoints_at_start = engine->num_keypoints();
  site.stats.build_s = std::chrono::duration<double>(Clock::now() - start).count();

  for (size_t i = 0; i < sequences.size(); ++i) {
    const Sequence& s = sequences[i];
    // A refused teach still streams its frames: every detection there is a cross-detection.
    std::unique_ptr<Method> view = CreateSharedEngineMethod(engine.get(), ids[i], s.name);
    SequenceRun run = RunSequenceWith(view.get(), s, method, stride, max_frames, on_frame, cancel);
    run.method = SiteLabel(method.label);
    if (!teach_errors[i].empty()) {
      run.teach_error = teach_errors[i];
      run.views_after_teach = -1;
    }
    site.runs.push_back(std::move(run));
  }
  site.stats.views_at_end = engine->num_views();
  return site;
}

}  // namespace reacq::eval
