#include "tests/bench/bench_data.h"

#include <chrono>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace reacq::bench {

StatusOr<cv::Mat> LoadFrame(const std::string& path) {
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) return NotFound("cannot read image " + path);
  if (image.cols == kFrameWidth && image.rows == kFrameHeight) return image;
  cv::Mat scaled;
  cv::resize(image, scaled, cv::Size(kFrameWidth, kFrameHeight), 0, 0, cv::INTER_LINEAR);
  return scaled;
}

std::vector<cv::Point2d> CellPolygon(int cell) {
  const double w = static_cast<double>(kFrameWidth) / kGridCols;
  const double h = static_cast<double>(kFrameHeight) / kGridRows;
  const int cx = cell % kGridCols;
  const int cy = cell / kGridCols;
  const double inset = 16.0;
  const double x0 = cx * w + inset, x1 = (cx + 1) * w - inset;
  const double y0 = cy * h + inset, y1 = (cy + 1) * h - inset;
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

FramePool::FramePool(std::string data_dir, FeatureOptions features)
    : data_dir_(std::move(data_dir)), features_(features) {}

StatusOr<const SourceFrame*> FramePool::GetPath(const std::string& path) {
  auto it = frames_.find(path);
  if (it != frames_.end()) return static_cast<const SourceFrame*>(it->second.get());
  StatusOr<cv::Mat> image = LoadFrame(path);
  if (!image.ok()) return image.status();
  auto frame = std::make_unique<SourceFrame>();
  frame->path = path;
  frame->image = *image;
  const auto t0 = std::chrono::steady_clock::now();
  StatusOr<FeatureSet> features = ExtractFeatures(frame->image, features_);
  extract_ms_total_ +=
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!features.ok()) return features.status();
  frame->features = std::move(*features);
  const SourceFrame* raw = frame.get();
  frames_[path] = std::move(frame);
  return raw;
}

StatusOr<const SourceFrame*> FramePool::Get(const Segment& segment, int index) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.jpg", segment.start + index * segment.step);
  return GetPath(data_dir_ + "/sequences/" + segment.sequence + "/frames/" + name);
}

std::vector<Segment> DefaultSegments() {
  // Frame-disjoint segments, 10 views each at most; otb_liquor and vot_book are 640x480,
  // tld_* 320x240 (so their frames, scaled up, hold fewer keypoints: a mix of content).
  return {
      {"otb_liquor", 1, 30},   {"vot_book", 1, 8},       {"tld_car", 1, 40},
      {"otb_liquor", 360, 30}, {"tld_david", 1, 35},     {"vot_book", 90, 8},
      {"otb_liquor", 720, 30}, {"tld_car", 480, 40},     {"otb_liquor", 1080, 30},
      {"tld_david", 380, 35},  {"otb_liquor", 1440, 30},
  };
}

View MakeView(const SourceFrame& frame, const std::vector<cv::Point2d>& polygon, int64_t id,
              int64_t timestamp_ns) {
  const std::vector<int> inside = KeypointsInPolygon(frame.features, polygon);
  const FeatureSet selected = SelectFeatures(frame.features, inside);
  View v;
  v.id = id;
  v.timestamp_ns = timestamp_ns;
  v.camera_id = "default";
  v.from_user = true;
  v.gesture = polygon;
  v.teach_gesture_undistorted = polygon;  // ideal camera; same region in every view
  v.image_width = frame.image.cols;
  v.image_height = frame.image.rows;
  v.points = selected.points;
  v.points_undistorted = selected.points;
  v.descriptors = selected.descriptors;
  v.scale_to_teach = 1.0;
  return v;
}

StatusOr<Database> BuildDatabase(const DatabaseSpec& spec, FramePool* pool,
                                 int min_teach_keypoints) {
  Database db;
  db.spec = spec;
  const std::vector<Segment> segments = DefaultSegments();
  const int cells = kGridCols * kGridRows;
  for (size_t s = 0; s < segments.size() && static_cast<int>(db.objects.size()) < spec.objects;
       ++s) {
    // Frames of this segment, loaded once for all its cells.
    std::vector<const SourceFrame*> frames;
    for (int m = 0; m < spec.views; ++m) {
      StatusOr<const SourceFrame*> f = pool->Get(segments[s], m);
      if (!f.ok()) return f.status();
      frames.push_back(*f);
    }
    for (int c = 0; c < cells && static_cast<int>(db.objects.size()) < spec.objects; ++c) {
      const std::vector<cv::Point2d> polygon = CellPolygon(c);
      if (static_cast<int>(KeypointsInPolygon(frames[0]->features, polygon).size()) <
          min_teach_keypoints) {
        continue;
      }
      Object o;
      o.id = static_cast<int64_t>(db.objects.size()) + 1;
      o.name = "bench " + segments[s].sequence + "@" + std::to_string(segments[s].start) +
               " cell " + std::to_string(c);
      o.created_ns = 1;
      for (int m = 0; m < spec.views; ++m) {
        o.views.push_back(MakeView(*frames[m], polygon, m + 1, 1 + m));
        db.total_keypoints += o.views.back().num_keypoints();
      }
      o.next_view_id = spec.views + 1;
      db.total_views += spec.views;
      db.objects.push_back(std::move(o));
    }
  }
  if (static_cast<int>(db.objects.size()) < spec.objects) {
    return FailedPrecondition("only " + std::to_string(db.objects.size()) +
                              " objects could be cut from the shared sequences; " +
                              std::to_string(spec.objects) + " asked");
  }
  return db;
}

Status FillStore(const Database& db, ObjectStore* store) {
  for (const Object& o : db.objects) REACQ_RETURN_IF_ERROR(store->InsertObject(o));
  return Status::Ok();
}

}  // namespace reacq::bench
