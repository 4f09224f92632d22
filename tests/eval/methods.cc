#include "tests/eval/methods.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <mutex>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#ifdef REACQ_EVAL_HAVE_TRACKING
#include <opencv2/tracking.hpp>
#include <opencv2/tracking/tracking_legacy.hpp>
#endif

#include "core/engine/reacquirer.h"
#include "core/store/object_store.h"

namespace reacq::eval {
namespace {

std::vector<cv::Point2f> ToCv(const std::vector<Point>& points) {
  std::vector<cv::Point2f> out;
  for (const Point& p : points) out.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
  return out;
}

std::vector<Point> BoxPolygon(double x, double y, double w, double h) {
  return {{x, y}, {x + w, y}, {x + w, y + h}, {x, y + h}};
}

// ---------------------------------------------------------------------------------------------
// The engine, through the public API the server uses.
class EngineMethod : public Method {
 public:
  explicit EngineMethod(const EngineOptions& options) : options_(options) {}
  // A view of a shared engine that already holds the object (site runs).
  EngineMethod(Reacquirer* shared, int64_t object_id, std::string camera)
      : options_(shared->options()), camera_(std::move(camera)), engine_(shared),
        object_id_(object_id) {
    auto summary = engine_->GetSummary(object_id_);
    if (summary.ok()) views_ = summary->num_views;
  }

  Status Teach(const TeachInput& input) override {
    // A memory store behind the engine, so that the revisit pass can load the grown model into
    // a second engine, as another server or a restart would.
    if (engine_ != nullptr && !owned_) return FailedPrecondition("the shared engine was taught");
    store_ = std::make_unique<MemoryObjectStore>();
    auto engine = Reacquirer::Create(options_, store_.get());
    if (!engine.ok()) return engine.status();
    owned_ = std::move(engine).value();
    engine_ = owned_.get();
    Frame frame;
    frame.image = *input.image;
    frame.timestamp_ns = input.timestamp_ns;
    frame.camera_id = camera_;
    Polygon gesture;
    for (const Point& p : input.polygon) gesture.emplace_back(p.x, p.y);
    auto taught = engine_->Teach(frame, gesture, input.name);
    if (!taught.ok()) return taught.status();
    object_id_ = taught->object_id;
    views_ = taught->num_views;
    return Status::Ok();
  }

  StatusOr<MethodStep> Detect(const FrameInput& input) override {
    MethodStep step;
    if (!engine_) return step;
    Frame frame;
    frame.image = *input.image;
    frame.timestamp_ns = input.timestamp_ns;
    frame.camera_id = camera_;
    auto result = engine_->Detect(frame);
    if (!result.ok()) return result.status();
    step.overlaps_resolved = result->overlaps_resolved;
    for (const Detection& d : result->detections) {
      MethodDetection out;
      out.confidence = d.confidence;
      out.num_inliers = d.num_inliers;
      out.num_matches = d.num_matches;
      out.view_index = d.view_index;
      out.source = d.source == DetectionSource::kTracked ? "tracked" : "reacquired";
      if (d.source == DetectionSource::kTracked) out.num_inliers = -1;
      out.guided = d.guided;
      out.bridged = d.bridged;
      if (d.source != DetectionSource::kTracked) out.anisotropy = d.anisotropy;
      for (const cv::Point2d& p : d.polygon) out.polygon.push_back({p.x, p.y});
      if (d.object_id != object_id_) {
        ++step.cross_detections;
        out.object = d.name.empty() ? "#" + std::to_string(d.object_id) : d.name;
        step.cross.push_back(std::move(out));
        continue;
      }
      step.detections.push_back(std::move(out));
    }
    for (const ViewAdded& v : result->views_added) {
      if (v.object_id != object_id_) continue;
      AddedView added;
      added.guided = v.guided;
      for (const cv::Point2d& p : v.region) added.polygon.push_back({p.x, p.y});
      step.views_added.push_back(std::move(added));
    }
    // Asked of the engine every frame rather than counted from views_added, so that the series
    // shows what the model really holds.
    auto summary = engine_->GetSummary(object_id_);
    if (summary.ok()) views_ = summary->num_views;
    step.num_views = views_;
    step.num_frame_features = result->num_frame_features;
    step.extract_ms = result->extract_ms;
    step.match_ms = result->match_ms;
    step.track_ms = result->track_ms;
    for (const TrackEnd& e : result->tracks_ended) {
      if (e.object_id != object_id_) continue;
      step.track_end += (step.track_end.empty() ? "" : " ") + e.check;
    }
    if (auto s = result->track_states.find(object_id_); s != result->track_states.end()) {
      step.track_state = TrackStateName(s->second);
    }
    return step;
  }

  int num_views() const override { return views_; }

  bool CanRevisit() const override { return owned_ != nullptr; }
  Status BeginRevisit() override {
    if (!owned_) return FailedPrecondition("nothing was taught");
    EngineOptions revisit = options_;
    revisit.augmentation.enabled = false;
    owned_.reset();  // the first engine's tracks go with it
    engine_ = nullptr;
    auto engine = Reacquirer::Create(revisit, store_.get());
    if (!engine.ok()) return engine.status();
    owned_ = std::move(engine).value();
    engine_ = owned_.get();
    camera_ = "revisit";
    return Status::Ok();
  }

 private:
  EngineOptions options_;
  std::unique_ptr<MemoryObjectStore> store_;
  std::string camera_ = "default";
  std::unique_ptr<Reacquirer> owned_;
  Reacquirer* engine_ = nullptr;  // owned_, or a shared engine
  int64_t object_id_ = 0;
  int views_ = 0;
};

// ---------------------------------------------------------------------------------------------
// find-object's single-view detector: SIFT on the teach patch and the frame, nearest-neighbour
// ratio test 0.8, cv::findHomography RANSAC (600 iterations, 10 px), at least 10 inliers, and
// obviously degenerate homographies rejected. The teach keypoints are those SIFT finds in the
// teach frame inside the gesture (a mask), not in a crop of it: a crop loses the keypoints near
// its border (tld_car's 90x39 box: 21 in the crop, 37 with the mask), which would make the
// baseline weaker than it needs to be.
class SvSiftMethod : public Method {
 public:
  static constexpr double kRatio = 0.8;
  static constexpr int kRansacIterations = 600;
  static constexpr double kRansacThresholdPx = 10.0;
  static constexpr int kMinInliers = 10;  // find-object's Homography/minimumInliers

  Status Teach(const TeachInput& input) override {
    cv::Mat grey;
    cv::cvtColor(*input.image, grey, cv::COLOR_BGR2GRAY);
    const std::vector<cv::Point2f> polygon = ToCv(input.polygon);
    std::vector<cv::Point> polygon_px;
    for (const cv::Point2f& p : polygon) polygon_px.emplace_back(cvRound(p.x), cvRound(p.y));
    cv::Mat mask = cv::Mat::zeros(grey.size(), CV_8U);
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{polygon_px}, cv::Scalar(255));
    if (cv::countNonZero(mask) == 0)
      return InvalidArgument("the teach polygon is outside the image");
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    sift_->detectAndCompute(grey, mask, keypoints, descriptors);
    for (size_t i = 0; i < keypoints.size(); ++i) {
      if (cv::pointPolygonTest(polygon, keypoints[i].pt, false) < 0) continue;
      teach_points_.push_back(keypoints[i].pt);
      teach_descriptors_.push_back(descriptors.row(static_cast<int>(i)));
    }
    if (static_cast<int>(teach_points_.size()) < kMinInliers) {
      return FailedPrecondition("sv-sift: " + std::to_string(teach_points_.size()) +
                                " keypoints in the teach patch; needs " +
                                std::to_string(kMinInliers));
    }
    teach_polygon_ = polygon;
    teach_area_ = std::abs(cv::contourArea(polygon, true));
    teach_orientation_ = cv::contourArea(polygon, true) > 0 ? 1 : -1;
    return Status::Ok();
  }

  StatusOr<MethodStep> Detect(const FrameInput& input) override {
    MethodStep step;
    if (teach_points_.empty()) return step;
    cv::Mat grey;
    cv::cvtColor(*input.image, grey, cv::COLOR_BGR2GRAY);
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    sift_->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
    if (keypoints.size() < 2) return step;
    std::vector<std::vector<cv::DMatch>> knn;
    matcher_.knnMatch(teach_descriptors_, descriptors, knn, 2);
    std::vector<cv::Point2f> from, to;
    for (const auto& m : knn) {
      if (m.size() < 2 || m[0].distance > kRatio * m[1].distance) continue;
      from.push_back(teach_points_[m[0].queryIdx]);
      to.push_back(keypoints[m[0].trainIdx].pt);
    }
    if (static_cast<int>(from.size()) < kMinInliers) return step;
    cv::Mat mask;
    const cv::Mat h = cv::findHomography(from, to, cv::RANSAC, kRansacThresholdPx, mask,
                                         kRansacIterations, 0.995);
    if (h.empty()) return step;
    const int inliers = cv::countNonZero(mask);
    if (inliers < kMinInliers) return step;
    std::vector<cv::Point2f> projected;
    cv::perspectiveTransform(teach_polygon_, projected, h);
    if (!Sane(projected, grey.cols, grey.rows)) return step;
    MethodDetection d;
    d.confidence = static_cast<double>(inliers) / static_cast<double>(teach_points_.size());
    d.num_inliers = inliers;
    d.num_matches = static_cast<int>(from.size());
    step.num_frame_features = static_cast<int>(keypoints.size());
    for (const cv::Point2f& p : projected) d.polygon.push_back({p.x, p.y});
    step.detections.push_back(std::move(d));
    return step;
  }

 private:
  // Obviously degenerate: not finite, folded or mirrored, area changed more than 16x, or mostly
  // outside the frame.
  bool Sane(const std::vector<cv::Point2f>& projected, int width, int height) const {
    for (const cv::Point2f& p : projected) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y)) return false;
    }
    std::vector<cv::Point2f> hull;
    cv::convexHull(projected, hull);
    if (projected.size() <= 4 && !cv::isContourConvex(projected)) return false;
    const double signed_area = cv::contourArea(projected, true);
    if ((signed_area > 0 ? 1 : -1) != teach_orientation_) return false;
    const double area = std::abs(signed_area);
    if (area < teach_area_ / 16.0 || area > teach_area_ * 16.0) return false;
    const std::vector<cv::Point2f> frame = {{0.f, 0.f},
                                            {static_cast<float>(width), 0.f},
                                            {static_cast<float>(width), static_cast<float>(height)},
                                            {0.f, static_cast<float>(height)}};
    std::vector<cv::Point2f> inside;
    const float inside_area = cv::intersectConvexConvex(hull, frame, inside, true);
    return inside_area >= 0.5 * cv::contourArea(hull);
  }

  cv::Ptr<cv::SIFT> sift_ = cv::SIFT::create();
  cv::BFMatcher matcher_{cv::NORM_L2};
  std::vector<cv::Point2f> teach_points_;
  cv::Mat teach_descriptors_;
  std::vector<cv::Point2f> teach_polygon_;
  double teach_area_ = 0.0;
  int teach_orientation_ = 1;
};

// ---------------------------------------------------------------------------------------------
#ifdef REACQ_EVAL_HAVE_TRACKING
// An OpenCV tracker initialised on the teach box; a frame where it reports failure has no
// detection.
class TrackerMethod : public Method {
 public:
  explicit TrackerMethod(std::string kind) : kind_(std::move(kind)) {}

  Status Teach(const TeachInput& input) override {
    const Box box = BoundingBoxOf(input.polygon);
    // TrackerTLD draws its fern classifiers with the C library's global rand() when initialised,
    // so its result depended on the TLD runs done before in the process (tld on the first 300
    // frames of tld_car: F1 0.89 after vot_book, 0.82 alone). Initialisations are serialised and
    // start from rand()'s initial state, as in a fresh process.
    static std::mutex init_mutex;
    std::lock_guard<std::mutex> lock(init_mutex);
    std::srand(1);
    try {
      if (kind_ == "csrt") {
        modern_ = cv::TrackerCSRT::create();
      } else if (kind_ == "kcf") {
        modern_ = cv::TrackerKCF::create();
      } else if (kind_ == "tld") {
        legacy_ = cv::legacy::TrackerTLD::create();
      } else if (kind_ == "medianflow") {
        legacy_ = cv::legacy::TrackerMedianFlow::create();
      } else {
        return InvalidArgument("unknown tracker " + kind_);
      }
      if (modern_) {
        modern_->init(*input.image,
                      cv::Rect(cvRound(box.x), cvRound(box.y), cvRound(box.w), cvRound(box.h)));
      } else if (!legacy_->init(*input.image, cv::Rect2d(box.x, box.y, box.w, box.h))) {
        return Internal(kind_ + ": the tracker refused to initialise on the teach box");
      }
    } catch (const cv::Exception& e) {
      return Internal(kind_ + ": OpenCV error on initialisation: " + e.what());
    }
    return Status::Ok();
  }

  StatusOr<MethodStep> Detect(const FrameInput& input) override {
    MethodStep step;
    bool ok = false;
    cv::Rect2d r;
    try {
      if (modern_) {
        cv::Rect ri;
        ok = modern_->update(*input.image, ri);
        r = ri;
      } else if (legacy_) {
        ok = legacy_->update(*input.image, r);
      }
    } catch (const cv::Exception& e) {
      return Internal(kind_ + ": OpenCV error on frame " + std::to_string(input.frame) + ": " +
                      e.what());
    }
    if (ok && r.width > 0 && r.height > 0) {
      MethodDetection d;
      d.confidence = 1.0;  // the trackers report success/failure, not a comparable score
      d.polygon = BoxPolygon(r.x, r.y, r.width, r.height);
      step.detections.push_back(std::move(d));
    }
    return step;
  }

 private:
  std::string kind_;
  cv::Ptr<cv::Tracker> modern_;
  cv::Ptr<cv::legacy::Tracker> legacy_;
};
#endif

// ---------------------------------------------------------------------------------------------
class OracleMethod : public Method {
 public:
  Status Teach(const TeachInput&) override { return Status::Ok(); }
  StatusOr<MethodStep> Detect(const FrameInput& input) override {
    MethodStep step;
    if (input.truth) {
      const Box& b = *input.truth;
      MethodDetection d;
      d.polygon = BoxPolygon(b.x, b.y, b.w, b.h);
      step.detections.push_back(std::move(d));
    }
    return step;
  }
};

bool IsTracker(const std::string& kind) {
  return kind == "csrt" || kind == "kcf" || kind == "tld" || kind == "medianflow";
}

}  // namespace

const std::vector<std::string>& KnownMethods() {
  static const std::vector<std::string> kMethods = {"reacq", "single-view", "sv-sift",    "csrt",
                                                    "kcf",   "tld",         "medianflow", "oracle"};
  return kMethods;
}

std::string MethodUnavailableReason(const std::string& kind) {
  if (std::find(KnownMethods().begin(), KnownMethods().end(), kind) == KnownMethods().end()) {
    return "unknown method";
  }
#ifndef REACQ_EVAL_HAVE_TRACKING
  if (IsTracker(kind)) {
    return "this reacq-eval was built without OpenCV's tracking module (opencv_tracking, from "
           "libopencv-contrib-dev); install it and rebuild to run the trackers";
  }
#endif
  return "";
}

std::unique_ptr<Method> CreateSharedEngineMethod(Reacquirer* engine, int64_t object_id,
                                                 const std::string& camera) {
  return std::make_unique<EngineMethod>(engine, object_id, camera);
}

StatusOr<std::unique_ptr<Method>> CreateMethod(const MethodSpec& spec) {
  const std::string why = MethodUnavailableReason(spec.kind);
  if (!why.empty()) return InvalidArgument("method '" + spec.kind + "': " + why);
  if (spec.is_engine()) {
    EngineOptions options = spec.engine;
    if (spec.kind == "single-view") options.augmentation.enabled = false;
    return std::unique_ptr<Method>(new EngineMethod(options));
  }
  if (spec.kind == "sv-sift") return std::unique_ptr<Method>(new SvSiftMethod());
  if (spec.kind == "oracle") return std::unique_ptr<Method>(new OracleMethod());
#ifdef REACQ_EVAL_HAVE_TRACKING
  if (IsTracker(spec.kind)) return std::unique_ptr<Method>(new TrackerMethod(spec.kind));
#endif
  return InvalidArgument("method '" + spec.kind + "' cannot be created");
}

}  // namespace reacq::eval
