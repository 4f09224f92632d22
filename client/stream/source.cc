#include "client/stream/source.h"

#include <glob.h>
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>

namespace reacq::stream {
namespace {

namespace fs = std::filesystem;

bool IsImageFile(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  static const std::vector<std::string> kExts = {".jpg", ".jpeg", ".png", ".bmp",  ".pgm",
                                                 ".ppm", ".pnm",  ".tif", ".tiff", ".webp"};
  return std::find(kExts.begin(), kExts.end(), ext) != kExts.end();
}

class ImageListSource : public FrameSource {
 public:
  ImageListSource(std::vector<std::string> paths, double fps, std::string description)
      : paths_(std::move(paths)), fps_(fps), description_(std::move(description)) {}

  bool Read(SourceFrame* frame) override {
    while (next_ < paths_.size()) {
      const std::string& path = paths_[next_++];
      cv::Mat image;
      try {
        image = cv::imread(path, cv::IMREAD_ANYCOLOR);
      } catch (const cv::Exception& e) {
        image.release();
      }
      if (image.empty()) {
        std::cerr << "reacq-stream: skipping unreadable image " << path << "\n";
        continue;
      }
      frame->image = image;
      frame->number = static_cast<int>(next_);
      frame->name = fs::path(path).filename().string();
      frame->media_time_s = (frame->number - 1) / (fps_ > 0 ? fps_ : 1.0);
      return true;
    }
    return false;
  }
  bool Rewind() override {
    next_ = 0;
    return true;
  }
  bool live() const override { return false; }
  double fps() const override { return 0.0; }
  std::string Describe() const override { return description_; }

 private:
  std::vector<std::string> paths_;
  double fps_;
  std::string description_;
  size_t next_ = 0;
};

class VideoSource : public FrameSource {
 public:
  VideoSource(std::unique_ptr<cv::VideoCapture> capture, bool live, std::string description,
              std::string reopen_spec)
      : capture_(std::move(capture)),
        live_(live),
        description_(std::move(description)),
        reopen_spec_(std::move(reopen_spec)),
        opened_(std::chrono::steady_clock::now()) {
    fps_ = capture_->get(cv::CAP_PROP_FPS);
    if (!std::isfinite(fps_) || fps_ <= 0 || fps_ > 1000) fps_ = 0;
  }

  bool Read(SourceFrame* frame) override {
    cv::Mat image;
    try {
      if (!capture_->read(image) || image.empty()) return false;
    } catch (const cv::Exception& e) {
      std::cerr << "reacq-stream: " << description_ << ": " << e.what() << "\n";
      return false;
    }
    frame->image = image;
    frame->number = ++count_;
    if (live_) {
      frame->media_time_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - opened_).count();
    } else {
      const double ms = capture_->get(cv::CAP_PROP_POS_MSEC);
      frame->media_time_s = std::isfinite(ms) && ms > 0 ? ms / 1000.0
                            : fps_ > 0                  ? (count_ - 1) / fps_
                                                        : count_ - 1;
    }
    return true;
  }
  bool Rewind() override {
    if (live_) return false;
    count_ = 0;
    if (capture_->set(cv::CAP_PROP_POS_FRAMES, 0)) return true;
    capture_ = std::make_unique<cv::VideoCapture>(reopen_spec_);
    return capture_->isOpened();
  }
  bool live() const override { return live_; }
  double fps() const override { return fps_; }
  std::string Describe() const override { return description_; }

 private:
  std::unique_ptr<cv::VideoCapture> capture_;
  bool live_;
  std::string description_;
  std::string reopen_spec_;
  std::chrono::steady_clock::time_point opened_;
  double fps_ = 0;
  int count_ = 0;
};

bool AllDigits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

StatusOr<std::unique_ptr<FrameSource>> OpenCapture(const std::string& spec, bool live) {
  auto capture = std::make_unique<cv::VideoCapture>();
  try {
    if (AllDigits(spec)) {
      capture->open(std::stoi(spec));
    } else {
      capture->open(spec);
    }
  } catch (const cv::Exception& e) {
    return InvalidArgument("cannot open " + spec + ": " + e.what());
  }
  if (!capture->isOpened()) {
    return InvalidArgument("cannot open " + spec + " as a video (OpenCV VideoCapture failed)");
  }
  const std::string what = live ? "live " + spec : "video " + spec;
  return std::unique_ptr<FrameSource>(
      std::make_unique<VideoSource>(std::move(capture), live, what, spec));
}

std::vector<std::string> SplitRow(const std::string& line) {
  std::string s = line;
  std::replace(s.begin(), s.end(), ',', ' ');
  std::replace(s.begin(), s.end(), ';', ' ');
  std::replace(s.begin(), s.end(), '\t', ' ');
  std::istringstream in(s);
  std::vector<std::string> fields;
  std::string f;
  while (in >> f) fields.push_back(f);
  return fields;
}

bool ToDouble(const std::string& s, double* out) {
  try {
    size_t used = 0;
    *out = std::stod(s, &used);
    return used == s.size() && std::isfinite(*out);
  } catch (...) {
    return false;
  }
}

}  // namespace

StatusOr<std::unique_ptr<FrameSource>> OpenSource(const std::string& spec, double images_fps) {
  if (spec.empty()) return InvalidArgument("empty source");
  if (spec.find("://") != std::string::npos) {
    const bool file_url = spec.rfind("file://", 0) == 0;
    return OpenCapture(spec, !file_url);
  }
  if (AllDigits(spec) || spec.rfind("/dev/video", 0) == 0) {
    if (!AllDigits(spec) && !fs::exists(spec)) return NotFound("no camera device " + spec);
    return OpenCapture(spec, /*live=*/true);
  }
  std::error_code ec;
  if (fs::is_directory(spec, ec)) {
    std::vector<std::string> paths;
    for (const auto& entry : fs::directory_iterator(spec, ec)) {
      if (entry.is_regular_file() && IsImageFile(entry.path().string())) {
        paths.push_back(entry.path().string());
      }
    }
    std::sort(paths.begin(), paths.end());
    if (paths.empty()) return NotFound("no image files in directory " + spec);
    const std::string what = std::to_string(paths.size()) + " images in " + spec;
    return std::unique_ptr<FrameSource>(
        std::make_unique<ImageListSource>(std::move(paths), images_fps, what));
  }
  if (spec.find_first_of("*?[") != std::string::npos) {
    glob_t g{};
    const int rc = glob(spec.c_str(), 0, nullptr, &g);
    std::vector<std::string> paths;
    if (rc == 0) {
      for (size_t i = 0; i < g.gl_pathc; ++i) paths.push_back(g.gl_pathv[i]);
    }
    globfree(&g);
    std::sort(paths.begin(), paths.end());
    if (paths.empty()) return NotFound("no file matches " + spec);
    const std::string what = std::to_string(paths.size()) + " images matching " + spec;
    return std::unique_ptr<FrameSource>(
        std::make_unique<ImageListSource>(std::move(paths), images_fps, what));
  }
  if (!fs::exists(spec, ec)) return NotFound("no such file or directory: " + spec);
  if (IsImageFile(spec)) {
    return std::unique_ptr<FrameSource>(std::make_unique<ImageListSource>(
        std::vector<std::string>{spec}, images_fps, "image " + spec));
  }
  return OpenCapture(spec, /*live=*/false);
}

StatusOr<PoseTable> PoseTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot open pose file " + path);
  PoseTable table;
  std::vector<std::pair<double, RobotPose>> rows;
  std::string line;
  int n = 0;
  bool first = true;
  while (std::getline(in, line)) {
    ++n;
    const auto fields = SplitRow(line);
    if (fields.empty() || fields[0][0] == '#') continue;
    const bool is_first = first;
    first = false;
    double values[7];
    bool numeric = fields.size() >= 7;
    for (size_t i = 0; numeric && i < 7; ++i) numeric = ToDouble(fields[i], &values[i]);
    if (!numeric) {
      if (is_first && !ToDouble(fields[0], &values[0])) {  // a header line
        std::string column = fields[0];
        std::transform(column.begin(), column.end(), column.begin(),
                       [](unsigned char c) { return std::tolower(c); });
        table.by_frame_ = column == "frame" || column == "frame_number" || column == "index";
        continue;
      }
      return InvalidArgument(path + ":" + std::to_string(n) +
                             ": expected 7 numbers (timestamp x y z roll pitch yaw), got \"" +
                             line + "\"");
    }
    rows.push_back(
        {values[0], RobotPose{values[1], values[2], values[3], values[4], values[5], values[6]}});
  }
  if (rows.empty()) return InvalidArgument(path + ": no pose rows");
  std::stable_sort(rows.begin(), rows.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [key, pose] : rows) {
    table.keys_.push_back(key);
    table.poses_.push_back(pose);
  }
  table.unix_times_ = !table.by_frame_ && table.keys_.front() >= 1e9;
  return table;
}

std::optional<RobotPose> PoseTable::Lookup(const SourceFrame& frame, double capture_unix_s,
                                           double max_gap_s) const {
  if (keys_.empty()) return std::nullopt;
  const double key = by_frame_ ? frame.number : unix_times_ ? capture_unix_s : frame.media_time_s;
  const auto it = std::lower_bound(keys_.begin(), keys_.end(), key);
  size_t best = keys_.size();
  double best_gap = 0;
  for (auto cand : {it, it == keys_.begin() ? it : it - 1}) {
    if (cand == keys_.end()) continue;
    const double gap = std::abs(*cand - key);
    if (best == keys_.size() || gap < best_gap) {
      best = static_cast<size_t>(cand - keys_.begin());
      best_gap = gap;
    }
  }
  if (best == keys_.size()) return std::nullopt;
  if (by_frame_ ? best_gap > 0.0 : best_gap > max_gap_s) return std::nullopt;
  return poses_[best];
}

}  // namespace reacq::stream
