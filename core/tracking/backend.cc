#include "core/tracking/backend.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include <spdlog/spdlog.h>
#ifdef REACQ_HAVE_CV_TRACKING
#include <opencv2/tracking.hpp>
#endif

#include "core/tracking/track_internal.h"

namespace reacq {

// A box tracker backend's state of one track (csrt, kcf).
struct BoxTracker {
#ifdef REACQ_HAVE_CV_TRACKING
  cv::Ptr<cv::Tracker> tracker;
#endif
  cv::Rect box;  // the tracker's box in the track's last frame
};

bool HaveCsrtBackend() {
#ifdef REACQ_HAVE_CV_TRACKING
  return true;
#else
  return false;
#endif
}

namespace {

using tracking_internal::ClippedBox;
using tracking_internal::Corners;
using tracking_internal::Flow;
using tracking_internal::FlowPoints;
using tracking_internal::RectIoU;
using tracking_internal::TopUpRing;

class LucasKanadeBackend final : public TrackBackend {
 public:
  const char* name() const override { return "lk"; }

  void Seed(Track* track, const TrackFrame& frame, const Polygon& polygon,
            const CameraCalibration& camera, const Homography& frame_from_teach,
            const TrackOptions& options) const override {
    TopUpRing(&track->ring, frame.grey, polygon, camera, frame_from_teach, options);
  }

  bool Move(Track& track, const TrackFrame& current, const CameraCalibration& camera,
            int frame_width, int frame_height, const TrackOptions& options,
            NormalisedFrames* normalised, TrackPrediction* p, Homography* step) const override {
    const TrackFrame& previous = track.frame;
    if (static_cast<int>(track.points.size()) < options.min_points) {
      std::ostringstream why;
      why << "only " << track.points.size() << " point(s) to track";
      p->reason = why.str();
      return false;
    }
    std::string reason;
    const std::vector<cv::Mat>* prev_pyramid = &previous.pyramid;
    const std::vector<cv::Mat>* cur_pyramid = &current.pyramid;
    NormalisedFrames own;  // for this call alone, when the caller keeps none
    if (!MotionOn(track, previous.pyramid, current.pyramid, current.timestamp_ns, camera,
                  frame_width, frame_height, options, p, step, &reason)) {
      if (options.normalise_window_px <= 0) {
        p->reason = reason;
        return false;
      }
      NormalisedFrames& cache = normalised != nullptr ? *normalised : own;
      prev_pyramid = &cache.For(previous.grey, options);
      cur_pyramid = &cache.For(current.grey, options);
      std::string normalised_reason;
      if (!MotionOn(track, *prev_pyramid, *cur_pyramid, current.timestamp_ns, camera, frame_width,
                    frame_height, options, p, step, &normalised_reason)) {
        p->reason = reason + "; on normalised contrast, " + normalised_reason;
        return false;
      }
      p->normalised = true;
    }
    // The ring around the region follows on the same pyramids.
    if (!track.ring.empty()) {
      std::vector<cv::Point2f> at;
      at.reserve(track.ring.size());
      for (const RingPoint& r : track.ring) at.push_back(r.at);
      const Flow flow = FlowPoints(
          *prev_pyramid, *cur_pyramid, at, frame_width, frame_height, options,
          PredictPoints(track.motion, at, (current.timestamp_ns - track.motion.ns) * 1e-9));
      for (size_t i = 0; i < flow.kept.size(); ++i) {
        RingPoint r = track.ring[flow.index[i]];
        r.at = flow.kept[i];
        ++r.age;
        p->ring.push_back(r);
      }
    }
    return true;
  }

  void Advance(Track* track, const TrackPrediction& prediction, const TrackFrame& current,
               const TrackOptions& options) const override {
    // Fewer than half the corners left: topped up with new ones inside the region.
    if (static_cast<int>(track->points.size()) * 2 >= options.max_points) return;
    std::vector<cv::Point2f> fresh =
        Corners(current.grey, prediction.polygon, options.max_points, options.seed_inset);
    for (const cv::Point2f& c : fresh) {
      if (static_cast<int>(track->points.size()) >= options.max_points) break;
      bool near = false;
      for (const cv::Point2f& q : track->points) {
        if (std::abs(q.x - c.x) < 3 && std::abs(q.y - c.y) < 3) {
          near = true;
          break;
        }
      }
      if (!near) track->points.push_back(c);
    }
  }

  bool HasBridge() const override { return true; }
  bool SeedsFromImage() const override { return false; }
  int64_t FrameBytesPerPixel() const override { return 0; }
  int64_t BytesPerTrack() const override { return 0; }

 private:
  // The per-frame motion of the region's points on these pyramids, fitted robustly in undistorted
  // px; false with the reason when it fails the test.
  static bool MotionOn(const Track& track, const std::vector<cv::Mat>& prev,
                       const std::vector<cv::Mat>& cur, int64_t cur_ns,
                       const CameraCalibration& camera,
                       int frame_width, int frame_height, const TrackOptions& options,
                       TrackPrediction* p, Homography* step, std::string* reason) {
    std::ostringstream r;
    const double dt = (cur_ns - track.motion.ns) * 1e-9;
    const Flow flow = FlowPoints(prev, cur, track.points, frame_width, frame_height, options,
                                 PredictPoints(track.motion, track.points, dt));
    p->num_points = static_cast<int>(flow.kept.size());
    p->points.clear();
    if (p->num_points < options.min_points) {
      r << p->num_points << " point(s) pass the forward-backward test (< " << options.min_points
        << ")";
      *reason = r.str();
      return false;
    }
    std::vector<cv::Point2d> from, to;
    for (size_t i = 0; i < flow.kept.size(); ++i) {
      from.emplace_back(track.points[flow.index[i]].x, track.points[flow.index[i]].y);
      to.emplace_back(flow.kept[i].x, flow.kept[i].y);
    }
    const std::vector<cv::Point2d> fu = UndistortPoints(camera, from);
    const std::vector<cv::Point2d> tu = UndistortPoints(camera, to);
    std::vector<cv::Point2f> f32(fu.begin(), fu.end()), t32(tu.begin(), tu.end());
    cv::Mat inl;
    cv::Mat m;
    if (options.motion == "homography" && p->num_points >= 8) {
      m = cv::findHomography(f32, t32, cv::RANSAC, 2.0, inl, 500, 0.995);
    } else if (options.motion == "affine") {
      m = cv::estimateAffine2D(f32, t32, inl, cv::RANSAC, 2.0, 500, 0.995, 10);
    } else {
      m = cv::estimateAffinePartial2D(f32, t32, inl, cv::RANSAC, 2.0, 500, 0.995, 10);
    }
    if (m.empty()) {
      *reason = "no motion fits the tracked points";
      return false;
    }
    *step = Homography::eye();
    for (int row = 0; row < m.rows; ++row) {
      for (int c = 0; c < 3; ++c) (*step)(row, c) = m.at<double>(row, c);
    }
    const int inliers = cv::countNonZero(inl);
    if (inliers < options.min_points ||
        inliers < options.min_inlier_fraction * static_cast<double>(p->num_points)) {
      r << "motion explains " << inliers << " of " << p->num_points << " points";
      *reason = r.str();
      return false;
    }
    for (int i = 0; i < inl.rows; ++i) {
      if (inl.at<uchar>(i)) p->points.push_back(flow.kept[i]);
    }
    return true;
  }
};

// An OpenCV CSRT model: measured 1.6-1.8 MB on 640x480 frames (boxes 40 x 40 to 300 x 300) and
// 6.5 MB for a 1500 x 1100 box on a 1600x1200 frame, rounded up. A KCF model holds a few of the
// box's feature maps, less than CSRT's: the same bound is kept for both.
constexpr int64_t kBoxTrackerBytesPerTrack = 8LL * 1024 * 1024;
// The camera's last frame keeps its BGR image, from which a box tracker seeds.
constexpr int64_t kBoxTrackerFrameBytesPerPixel = 3;

// One of OpenCV's box trackers on the region's bounding box: CSRT (translation and scale) or KCF
// (translation only: OpenCV's KCF keeps the box's size).
class BoxTrackerBackend final : public TrackBackend {
 public:
  enum class Kind { kCsrt, kKcf };
  explicit BoxTrackerBackend(Kind kind) : kind_(kind) {}
  const char* name() const override { return kind_ == Kind::kCsrt ? "csrt" : "kcf"; }

  void Seed(Track* track, const TrackFrame& frame, const Polygon& polygon,
            const CameraCalibration& /*camera*/, const Homography& /*frame_from_teach*/,
            const TrackOptions& /*options*/) const override {
#ifdef REACQ_HAVE_CV_TRACKING
    if (!frame.image.empty()) {
      const cv::Rect box = ClippedBox(polygon, frame.image.size());
      // A tracker already on this region (it was updated on this frame) keeps its model.
      if (!track->box || !track->box->tracker || RectIoU(track->box->box, box) < 0.7) {
        track->box = std::make_shared<BoxTracker>();
        if (box.width >= 8 && box.height >= 8) {
          if (kind_ == Kind::kCsrt) {
            track->box->tracker = cv::TrackerCSRT::create();
          } else {
            track->box->tracker = cv::TrackerKCF::create();
          }
          track->box->tracker->init(frame.image, box);
          track->box->box = box;
        }
      }
    }
#else
    (void)frame;
    (void)polygon;
#endif
    track->ring.clear();
  }

  bool Move(Track& track, const TrackFrame& current, const CameraCalibration& camera,
            int /*frame_width*/, int /*frame_height*/, const TrackOptions& /*options*/,
            NormalisedFrames* /*normalised*/, TrackPrediction* p, Homography* step) const override {
#ifdef REACQ_HAVE_CV_TRACKING
    if (!track.box || !track.box->tracker || current.image.empty()) {
      p->reason = std::string("no ") + name() + " tracker";
      return false;
    }
    cv::Rect r;
    if (!track.box->tracker->update(current.image, r) || r.area() <= 0) {
      p->reason = std::string(name()) + " lost the region";
      return false;
    }
    const cv::Rect before = track.box->box;
    track.box->box = r;
    const double s = std::sqrt(static_cast<double>(r.area()) / std::max(1, before.area()));
    const cv::Point2d c0 =
        UndistortPoint(camera, {before.x + before.width / 2.0, before.y + before.height / 2.0});
    const cv::Point2d c1 = UndistortPoint(camera, {r.x + r.width / 2.0, r.y + r.height / 2.0});
    *step = Homography(s, 0, c1.x - s * c0.x, 0, s, c1.y - s * c0.y, 0, 0, 1);
    p->num_points = 0;
    return true;
#else
    (void)track;
    (void)current;
    (void)camera;
    (void)step;
    p->reason = std::string("no ") + name() + " backend in this build";
    return false;
#endif
  }

  void Advance(Track*, const TrackPrediction&, const TrackFrame&,
               const TrackOptions&) const override {}

  bool HasBridge() const override { return false; }
  bool SeedsFromImage() const override { return true; }
  int64_t FrameBytesPerPixel() const override { return kBoxTrackerFrameBytesPerPixel; }
  int64_t BytesPerTrack() const override { return kBoxTrackerBytesPerTrack; }

 private:
  Kind kind_;
};

// Under track_method auto, Lucas-Kanade follows a region seeded with at least this many times
// the points a prediction needs (TrackOptions::min_points, 8): the forward-backward test and the
// inlier share (0.6) each drop points, and a region seeded with fewer is lost within a few
// frames. Derived, not tuned: 1.5x gave the same figures at strides 10 and 15 (session 20).
constexpr int kAutoCornersPerPoint = 2;

// Per track: Lucas-Kanade where the region holds enough corners, CSRT where it does not (a small
// or plain region), chosen again at each seed.
class AutoBackend final : public TrackBackend {
 public:
  AutoBackend(const TrackBackend& lk, const TrackBackend& box) : lk_(lk), box_(box) {}
  const char* name() const override { return "auto"; }

  void Seed(Track* track, const TrackFrame& frame, const Polygon& polygon,
            const CameraCalibration& camera, const Homography& frame_from_teach,
            const TrackOptions& options) const override {
    const size_t min_corners = static_cast<size_t>(kAutoCornersPerPoint * options.min_points);
    const TrackBackend& chosen = track->points.size() >= min_corners ? lk_ : box_;
    if (track->backend != &chosen) {
      spdlog::debug("track: object {} seeded with {} corner(s): {}", track->object_id,
                    track->points.size(), chosen.name());
    }
    track->backend = &chosen;
    chosen.Seed(track, frame, polygon, camera, frame_from_teach, options);
  }
  bool Move(Track& track, const TrackFrame& current, const CameraCalibration& camera,
            int frame_width, int frame_height, const TrackOptions& options,
            NormalisedFrames* normalised, TrackPrediction* p, Homography* step) const override {
    return Of(track).Move(track, current, camera, frame_width, frame_height, options, normalised,
                          p, step);
  }
  void Advance(Track* track, const TrackPrediction& prediction, const TrackFrame& current,
               const TrackOptions& options) const override {
    Of(*track).Advance(track, prediction, current, options);
  }
  bool HasBridge() const override { return lk_.HasBridge(); }
  bool SeedsFromImage() const override { return true; }
  int64_t FrameBytesPerPixel() const override { return box_.FrameBytesPerPixel(); }
  int64_t BytesPerTrack() const override { return box_.BytesPerTrack(); }

 private:
  const TrackBackend& Of(const Track& track) const {
    return track.backend != nullptr ? *track.backend : lk_;
  }
  const TrackBackend& lk_;
  const TrackBackend& box_;
};

}  // namespace

const TrackBackend* FindBackend(const std::string& method) {
  static const LucasKanadeBackend lk;
  // In a build without opencv_contrib's tracking module every csrt prediction fails ("no csrt
  // backend in this build"); TrackOptions::Check refuses the method there.
  static const BoxTrackerBackend csrt(BoxTrackerBackend::Kind::kCsrt);
  static const BoxTrackerBackend kcf(BoxTrackerBackend::Kind::kKcf);
  static const AutoBackend automatic(lk, csrt);
  if (method == lk.name()) return &lk;
  if (method == csrt.name()) return &csrt;
  if (method == kcf.name()) return &kcf;
  if (method == automatic.name()) return &automatic;
  return nullptr;
}

const TrackBackend& BackendOf(const Track& track, const TrackOptions& options) {
  return track.backend != nullptr ? *track.backend : BackendFor(options.method);
}

const TrackBackend& BackendFor(const std::string& method) {
  const TrackBackend* b = FindBackend(method);
  return b != nullptr ? *b : *FindBackend("lk");
}

}  // namespace reacq
