#include "tests/bench/bench_data.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/engine/options.h"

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
  return GridCellPolygon(cell, kGridCols, kGridRows, 16.0);
}

std::vector<cv::Point2d> GridCellPolygon(int cell, int cols, int rows, double inset) {
  const double w = static_cast<double>(kFrameWidth) / cols;
  const double h = static_cast<double>(kFrameHeight) / rows;
  const int cx = cell % cols;
  const int cy = cell / cols;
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

std::string FramePool::PathOf(const Segment& segment, int index) const {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.jpg", segment.File(index));
  return data_dir_ + "/sequences/" + segment.sequence + "/frames/" + name;
}

StatusOr<const SourceFrame*> FramePool::Get(const Segment& segment, int index) {
  return GetPath(PathOf(segment, index));
}

std::vector<Segment> DefaultSegments() {
  // Frame-disjoint segments of 10 frames, taken round-robin over the sequences so that small
  // databases mix content too. otb_liquor and vot_book are 640x480, tld_david 320x240 (scaled
  // up, few of its cells hold enough keypoints; tld_car's none).
  struct Sequence {
    const char* name;
    int step;      // frames between views
    int segments;  // of 10 * step frames each
  };
  const Sequence sequences[] = {{"otb_liquor", 15, 11}, {"vot_book", 4, 4}, {"tld_david", 18, 4}};
  std::vector<Segment> out;
  for (int k = 0; k < 11; ++k) {
    for (const Sequence& s : sequences) {
      if (k < s.segments) out.push_back({s.name, 1 + k * 10 * s.step, s.step, {}});
    }
  }
  return out;
}

std::vector<Segment> FineSegments(const std::string& data_dir, int views,
                                  const std::vector<std::string>& reserved) {
  // Frames a few apart (a view every 0.1-0.2 s of video), so that a segment's views differ as
  // augmentation's would; tld_car and otb_car4 are 320-360 px wide, so few cells of their
  // scaled frames hold enough keypoints, but some do.
  struct Sequence {
    const char* name;
    int step;
  };
  const Sequence sequences[] = {{"otb_liquor", 4}, {"vot_book", 2}, {"tld_david", 4},
                                {"otb_car4", 4},   {"tld_car", 4}};
  std::set<std::string> used(reserved.begin(), reserved.end());
  // The paper's SIFT (contrast 0.04) picks the frames, as it did when the segments were chosen.
  FramePool paths(data_dir, EngineOptions::Paper().features);
  for (const Segment& s : DefaultSegments()) {
    for (int m = 0; m < views; ++m) used.insert(paths.PathOf(s, m));
  }
  // Per sequence, its segments in order; then round-robin.
  std::vector<std::vector<Segment>> per_sequence;
  for (const Sequence& q : sequences) {
    per_sequence.emplace_back();
    const std::string dir = data_dir + "/sequences/" + q.name + "/frames";
    int file = 2;
    for (;;) {
      Segment seg{q.name, 0, q.step, {}};
      while (static_cast<int>(seg.files.size()) < views) {
        Segment probe{q.name, file, 1, {}};
        const std::string path = paths.PathOf(probe, 0);
        if (!std::filesystem::exists(path)) break;
        if (used.count(path) == 0) seg.files.push_back(file);
        file += q.step;
      }
      if (static_cast<int>(seg.files.size()) < views) break;
      seg.start = seg.files.front();
      for (int f : seg.files) used.insert(paths.PathOf(Segment{q.name, f, 1, {}}, 0));
      per_sequence.back().push_back(std::move(seg));
    }
  }
  std::vector<Segment> out;
  for (size_t k = 0;; ++k) {
    bool any = false;
    for (const auto& list : per_sequence) {
      if (k < list.size()) {
        out.push_back(list[k]);
        any = true;
      }
    }
    if (!any) break;
  }
  return out;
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
                                 int min_teach_keypoints,
                                 const std::vector<std::string>& reserved) {
  Database db;
  db.spec = spec;
  // The 4 x 3 objects, then (for a larger database) the 8 x 6 ones.
  std::vector<Segment> segments = DefaultSegments();
  const size_t num_default = segments.size();
  for (Segment& s : FineSegments(pool->data_dir(), spec.views, reserved)) {
    segments.push_back(std::move(s));
  }
  for (size_t s = 0; s < segments.size() && static_cast<int>(db.objects.size()) < spec.objects;
       ++s) {
    const bool fine = s >= num_default;
    const int cells = fine ? kFineGridCols * kFineGridRows : kGridCols * kGridRows;
    auto polygon_of = [fine](int c) {
      return fine ? GridCellPolygon(c, kFineGridCols, kFineGridRows, 8.0) : CellPolygon(c);
    };
    // The cells of this segment's first frame that hold enough keypoints; then its other
    // frames, loaded once for all its cells.
    StatusOr<const SourceFrame*> first = pool->Get(segments[s], 0);
    if (!first.ok()) return first.status();
    std::vector<int> usable;
    for (int c = 0; c < cells; ++c) {
      if (static_cast<int>(KeypointsInPolygon((*first)->features, polygon_of(c)).size()) >=
          min_teach_keypoints) {
        usable.push_back(c);
      }
    }
    if (usable.empty()) continue;
    std::vector<const SourceFrame*> frames = {*first};
    for (int m = 1; m < spec.views; ++m) {
      StatusOr<const SourceFrame*> f = pool->Get(segments[s], m);
      if (!f.ok()) return f.status();
      frames.push_back(*f);
    }
    const size_t objects_before = db.objects.size();
    for (int c : usable) {
      if (static_cast<int>(db.objects.size()) >= spec.objects) break;
      const std::vector<cv::Point2d> polygon = polygon_of(c);
      Object o;
      o.id = static_cast<int64_t>(db.objects.size()) + 1;
      o.name = "bench " + segments[s].sequence + "@" + std::to_string(segments[s].start) +
               (fine ? " fine cell " : " cell ") + std::to_string(c);
      o.created_ns = 1;
      for (int m = 0; m < spec.views; ++m) {
        o.views.push_back(MakeView(*frames[m], polygon, m + 1, 1 + m));
        db.total_keypoints += o.views.back().num_keypoints();
      }
      o.next_view_id = spec.views + 1;
      db.total_views += spec.views;
      db.objects.push_back(std::move(o));
    }
    db.sources.push_back(segments[s].sequence + "@" + std::to_string(segments[s].start) + " step " +
                         std::to_string(segments[s].step) + (fine ? " (8x6)" : "") + ": " +
                         std::to_string(db.objects.size() - objects_before) + " objects");
  }
  if (static_cast<int>(db.objects.size()) < spec.objects) {
    return FailedPrecondition("only " + std::to_string(db.objects.size()) +
                              " objects could be cut from the shared sequences (4x3 and 8x6 cells); " +
                              std::to_string(spec.objects) + " asked");
  }
  return db;
}

Status FillStore(const Database& db, ObjectStore* store) {
  for (const Object& o : db.objects) REACQ_RETURN_IF_ERROR(store->InsertObject(o));
  return Status::Ok();
}

}  // namespace reacq::bench
