#include "core/tracking/track.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "core/tracking/backend.h"
#include "core/tracking/track_internal.h"

namespace reacq {

Status TrackOptions::Check() const {
  auto bad = [](const std::string& what) { return InvalidArgument("track option " + what); };
  if (max_frames < 0) return bad("track_max_frames must be >= 0");
  if (!(max_gap_s >= 0.0) || !std::isfinite(max_gap_s)) return bad("track_max_gap_s must be >= 0");
  if (!(max_step_s > 0.0) || !std::isfinite(max_step_s)) return bad("track_max_step_s must be > 0");
  if (method != "lk" && method != "csrt" && method != "kcf" && method != "auto") {
    return bad("track_method = '" + method + "' must be lk, csrt, kcf or auto");
  }
  if (method != "lk" && !HaveCsrtBackend()) {
    return bad("track_method = " + method +
               ": this build has no OpenCV tracking module (libopencv-contrib-dev)");
  }
  if (window_px < 5 || window_px > 101) return bad("track_window_px must be in [5, 101]");
  if (pyramid_levels < 0 || pyramid_levels > 8) return bad("track_pyramid_levels must be in [0, 8]");
  if (max_points < 4) return bad("track_max_points must be >= 4");
  if (min_points < 4 || min_points > max_points) {
    return bad("track_min_points must be in [4, track_max_points]");
  }
  if (!(max_fb_error_px > 0.0)) return bad("track_max_fb_error_px must be > 0");
  if (max_cameras < 1) return bad("track_max_cameras must be >= 1");
  if (max_per_camera < 1 || max_per_camera > 100000) {
    return bad("track_max_per_camera = " + std::to_string(max_per_camera) +
               " must be in [1, 100000]");
  }
  if (!(seed_inset > 0.0 && seed_inset <= 1.0)) return bad("track_seed_inset must be in (0, 1]");
  if (!(min_inlier_fraction >= 0.0 && min_inlier_fraction <= 1.0)) {
    return bad("track_min_inlier_fraction must be in [0, 1]");
  }
  if (motion != "similarity" && motion != "affine" && motion != "homography") {
    return bad("track_motion = '" + motion + "' must be similarity, affine or homography");
  }
  if (!(max_step_scale >= 1.0)) return bad("track_max_step_scale must be >= 1");
  if (!(min_ncc >= -1.0 && min_ncc <= 1.0)) return bad("track_min_ncc must be in [-1, 1]");
  if (!(confidence_half_life_s > 0.0)) return bad("track_confidence_half_life_s must be > 0");
  if (!(guided_radius_px > 0.0)) return bad("guided_radius_px must be > 0");
  if (!(guided_min_similarity > 0.0 && guided_min_similarity <= 1.0)) {
    return bad("guided_min_similarity must be in (0, 1]");
  }
  if (!(guided_max_distance_ratio > 0.0 && guided_max_distance_ratio <= 1.0)) {
    return bad("guided_ratio must be in (0, 1]");
  }
  if (!(guided_refine_radius_px >= 0.0)) return bad("guided_refine_radius_px must be >= 0");
  if (!(guided_refine_similarity > 0.0 && guided_refine_similarity <= 1.0)) {
    return bad("guided_refine_similarity must be in (0, 1]");
  }
  if (!(guided_min_iou >= 0.0 && guided_min_iou <= 1.0)) return bad("guided_min_iou must be in [0, 1]");
  if (!(guided_simpler_model >= 0.0 && guided_simpler_model <= 1.0)) {
    return bad("guided_simpler_model must be in [0, 1]");
  }
  if (!(guided_h_min >= 1.0)) return bad("guided_h_min must be >= 1");
  if (!(guided_augment_min_iou >= 0.0 && guided_augment_min_iou <= 1.0)) {
    return bad("guided_augment_min_iou must be in [0, 1]");
  }
  if (!(guided_augment_min_track_scale == 0.0 ||
        (guided_augment_min_track_scale >= 1.0 && std::isfinite(guided_augment_min_track_scale)))) {
    return bad("guided_augment_min_track_scale = " + std::to_string(guided_augment_min_track_scale) +
               " must be 0 (no test) or >= 1");
  }
  if (guided_min_frame_gap < 0) {
    return bad("guided_min_frame_gap = " + std::to_string(guided_min_frame_gap) + " must be >= 0");
  }
  if (guided_min_inliers_for_new_view < 4) {
    return bad("guided_min_inliers_for_new_view must be >= 4");
  }
  if (!(guided_t_c_augment >= 0.0 && guided_t_c_augment <= 1.0)) {
    return bad("guided_t_c_augment must be in [0, 1]");
  }
  if (!(min_seed_confidence >= 0.0 && min_seed_confidence <= 1.0)) {
    return bad("track_min_seed_confidence must be in [0, 1]");
  }
  if (min_seed_inliers < 0) return bad("track_min_seed_inliers must be >= 0");
  if (reacquire_every_n < 1) return bad("reacquire_every_n must be >= 1");
  if (normalise_window_px != 0 && (normalise_window_px < 3 || normalise_window_px > 101)) {
    return bad("track_normalise_window_px = " + std::to_string(normalise_window_px) +
               " must be 0 (no fallback) or in [3, 101]");
  }
  if (!(bridge_max_s >= 0.0) || !std::isfinite(bridge_max_s)) {
    return bad("track_bridge_max_s must be >= 0 (0 = no bridge)");
  }
  if (!(bridge_min_ncc_previous >= -1.0 && bridge_min_ncc_previous <= 1.0)) {
    return bad("track_bridge_min_ncc_previous must be in [-1, 1]");
  }
  if (bridge_motion_frames < 1) return bad("track_bridge_motion_frames must be >= 1");
  if (!(bridge_min_ncc_normalised >= -1.0 && bridge_min_ncc_normalised <= 1.0)) {
    return bad("track_bridge_min_ncc_normalised must be in [-1, 1]");
  }
  if (!(bridge_max_ring_explained >= 0.0 && bridge_max_ring_explained <= 1.0)) {
    return bad("track_bridge_max_ring_explained must be in [0, 1]");
  }
  if (bridge_min_ring_points < 1) return bad("track_bridge_min_ring_points must be >= 1");
  if (ring_max_points < bridge_min_ring_points || ring_max_points > 10000) {
    return bad("track_ring_max_points must be in [track_bridge_min_ring_points, 10000]");
  }
  return Status::Ok();
}

TrackFrame MakeTrackFrame(const cv::Mat& image, int64_t timestamp_ns, const TrackOptions& options) {
  TrackFrame f;
  f.timestamp_ns = timestamp_ns;
  f.image = image;
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  } else {
    grey = image;
  }
  if (grey.depth() != CV_8U) grey.convertTo(grey, CV_8U, 1.0 / 257.0);
  f.grey = grey.clone();
  // Without the derivative images: a fifth of the memory; Lucas-Kanade computes them itself.
  cv::buildOpticalFlowPyramid(f.grey, f.pyramid, cv::Size(options.window_px, options.window_px),
                              options.pyramid_levels, false);
  return f;
}

namespace {

// The local mean of `src` over a window_px square window and the local standard deviation,
// floored at kNormaliseMinStdDev, both CV_32F: the one statistics step of the two contrast
// normalisations (of frames and of appearance patches). The standard deviation is computed in
// place over the mean square, so the pair costs 8 B per pixel.
void LocalMeanAndStdDev(const cv::Mat& src, int window_px, cv::Mat* mean, cv::Mat* sd) {
  const cv::Size win(window_px, window_px);
  cv::boxFilter(src, *mean, CV_32F, win, cv::Point(-1, -1), true, cv::BORDER_REPLICATE);
  cv::sqrBoxFilter(src, *sd, CV_32F, win, cv::Point(-1, -1), true, cv::BORDER_REPLICATE);
  constexpr float kMinVar = static_cast<float>(kNormaliseMinStdDev * kNormaliseMinStdDev);
  for (int y = 0; y < src.rows; ++y) {
    const float* m = mean->ptr<float>(y);
    float* q = sd->ptr<float>(y);
    for (int x = 0; x < src.cols; ++x) q[x] = std::sqrt(std::max(q[x] - m[x] * m[x], kMinVar));
  }
}

}  // namespace

cv::Mat NormaliseLocalContrast(const cv::Mat& grey, int window_px) {
  CV_Assert(grey.type() == CV_8UC1);
  // Two float images (the local mean and standard deviation) besides the result: 9 B per pixel.
  cv::Mat mean, sd;
  LocalMeanAndStdDev(grey, window_px, &mean, &sd);
  cv::Mat out(grey.size(), CV_8U);
  for (int y = 0; y < grey.rows; ++y) {
    const uchar* g = grey.ptr<uchar>(y);
    const float* m = mean.ptr<float>(y);
    const float* d = sd.ptr<float>(y);
    uchar* o = out.ptr<uchar>(y);
    for (int x = 0; x < grey.cols; ++x) {
      // +-3.2 standard deviations span the 8 bits Lucas-Kanade works on.
      o[x] = cv::saturate_cast<uchar>(128.0f + 40.0f * (static_cast<float>(g[x]) - m[x]) / d[x]);
    }
  }
  return out;
}

const std::vector<cv::Mat>& NormalisedFrames::For(const cv::Mat& grey, const TrackOptions& options) {
  for (const Entry& e : entries_) {
    if (e.grey.data == grey.data && e.grey.size() == grey.size()) return e.pyramid;
  }
  Entry e;
  e.grey = grey;
  cv::buildOpticalFlowPyramid(NormaliseLocalContrast(grey, options.normalise_window_px), e.pyramid,
                              cv::Size(options.window_px, options.window_px),
                              options.pyramid_levels, false);
  ++built_;
  entries_.push_back(std::move(e));
  return entries_.back().pyramid;
}

namespace {

// Canonical patch: the teach gesture's bounding box, its longer side kPatchSide px.
constexpr int kPatchSide = 40;

cv::Matx33d PatchFromTeach(const Polygon& teach_gesture, cv::Size* size) {
  const cv::Rect2d box = BoundingBox(teach_gesture);
  const double side = std::max(box.width, box.height);
  const double s = side > 0 ? kPatchSide / side : 1.0;
  *size = cv::Size(std::max(4, static_cast<int>(std::lround(box.width * s))),
                   std::max(4, static_cast<int>(std::lround(box.height * s))));
  return cv::Matx33d(s, 0, -box.x * s, 0, s, -box.y * s, 0, 0, 1);
}

// Ring corners: inside the region's bounding box grown kRingOuter times about its centroid and
// outside the region grown kRingInner times.
constexpr double kRingInner = 1.15;
constexpr double kRingOuter = 2.0;
// A ring corner moved with the region when within this of where the region's motion puts it, px.
constexpr double kRingExplainedPx = 3.0;

// The ring around `polygon` (observed px): its box (the polygon's bounding box grown kRingOuter
// times about the centroid, clipped to the frame) and, in the box's coordinates, a mask of the
// part outside the polygon grown kRingInner times. An empty box when too small.
cv::Rect RingBox(const Polygon& polygon, const cv::Size& frame, cv::Mat* mask) {
  const cv::Point2d c = Centroid(polygon);
  const cv::Rect2d b = BoundingBox(polygon);
  const cv::Rect outer =
      cv::Rect(cvRound(c.x - kRingOuter * b.width / 2), cvRound(c.y - kRingOuter * b.height / 2),
               cvRound(kRingOuter * b.width), cvRound(kRingOuter * b.height)) &
      cv::Rect(0, 0, frame.width, frame.height);
  if (outer.area() < 16) return cv::Rect();
  *mask = cv::Mat(outer.size(), CV_8U, cv::Scalar(255));
  std::vector<cv::Point> px;
  for (const cv::Point2d& p : polygon) {
    px.emplace_back(cvRound(c.x + kRingInner * (p.x - c.x)) - outer.x,
                    cvRound(c.y + kRingInner * (p.y - c.y)) - outer.y);
  }
  cv::fillPoly(*mask, std::vector<std::vector<cv::Point>>{px}, cv::Scalar(0));
  return outer;
}

}  // namespace

namespace tracking_internal {

std::vector<cv::Point2f> Corners(const cv::Mat& grey, const Polygon& polygon, int max_points,
                                 double inset) {
  cv::Mat mask = cv::Mat::zeros(grey.size(), CV_8U);
  std::vector<cv::Point> px;
  const cv::Point2d c = Centroid(polygon);
  for (const cv::Point2d& p : polygon) {
    px.emplace_back(cvRound(c.x + inset * (p.x - c.x)), cvRound(c.y + inset * (p.y - c.y)));
  }
  cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{px}, cv::Scalar(255));
  std::vector<cv::Point2f> corners;
  if (cv::countNonZero(mask) < 16) return corners;
  // goodFeaturesToTrack's quality is relative to the region's strongest corner: a flat region
  // would still yield "corners". Nothing to track where the grey levels barely vary.
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey, mean, stddev, mask);
  if (stddev[0] < 4.0) return corners;
  cv::goodFeaturesToTrack(grey, corners, max_points, 0.005, 3.0, mask, 5);
  return corners;
}

void TopUpRing(std::vector<RingPoint>* ring, const cv::Mat& grey, const Polygon& polygon,
               const CameraCalibration& camera, const Homography& frame_from_teach,
               const TrackOptions& options) {
  if (options.bridge_max_s <= 0.0 || polygon.size() < 3) return;
  if (static_cast<int>(ring->size()) * 2 >= options.ring_max_points) return;
  // The mask and the search on the ring's box only, in its coordinates.
  cv::Mat mask;
  const cv::Rect outer = RingBox(polygon, grey.size(), &mask);
  if (outer.empty()) return;
  const cv::Mat crop = grey(outer);
  // As in Corners: where the grey levels barely vary, goodFeaturesToTrack's relative quality
  // would still return noise.
  cv::Scalar mean, stddev;
  cv::meanStdDev(crop, mean, stddev, mask);
  if (stddev[0] < 4.0) return;
  for (const RingPoint& r : *ring) {
    cv::circle(mask, cv::Point(cvRound(r.at.x) - outer.x, cvRound(r.at.y) - outer.y), 3,
               cv::Scalar(0), -1);
  }
  std::vector<cv::Point2f> corners;
  const int want = options.ring_max_points - static_cast<int>(ring->size());
  cv::goodFeaturesToTrack(crop, corners, want, 0.01, 3.0, mask, 5);
  const Homography teach_from_frame = frame_from_teach.inv();
  for (const cv::Point2f& q : corners) {
    RingPoint r;
    r.at = q + cv::Point2f(static_cast<float>(outer.x), static_cast<float>(outer.y));
    r.teach[0] = r.teach[1] =
        Apply(teach_from_frame, UndistortPoint(camera, cv::Point2d(r.at.x, r.at.y)));
    ring->push_back(r);
  }
}

Flow FlowPoints(const std::vector<cv::Mat>& prev, const std::vector<cv::Mat>& cur,
                const std::vector<cv::Point2f>& points, int frame_width, int frame_height,
                const TrackOptions& options, const std::vector<cv::Point2f>& guess) {
  Flow out;
  if (points.empty()) return out;
  const cv::Size win(options.window_px, options.window_px);
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  std::vector<cv::Point2f> fwd, back;
  std::vector<uchar> st1, st2;
  std::vector<float> err;
  if (guess.size() == points.size()) {
    fwd = guess;
    cv::calcOpticalFlowPyrLK(prev, cur, points, fwd, st1, err, win, options.pyramid_levels, term,
                             cv::OPTFLOW_USE_INITIAL_FLOW);
  } else {
    cv::calcOpticalFlowPyrLK(prev, cur, points, fwd, st1, err, win, options.pyramid_levels, term);
  }
  back = points;
  cv::calcOpticalFlowPyrLK(cur, prev, fwd, back, st2, err, win, options.pyramid_levels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  for (size_t i = 0; i < points.size(); ++i) {
    if (!st1[i] || !st2[i]) continue;
    if (cv::norm(points[i] - back[i]) > options.max_fb_error_px) continue;
    if (fwd[i].x < 0 || fwd[i].y < 0 || fwd[i].x >= frame_width || fwd[i].y >= frame_height) {
      continue;
    }
    out.kept.push_back(fwd[i]);
    out.index.push_back(i);
  }
  return out;
}

}  // namespace tracking_internal

AppearancePatch WarpAppearance(const cv::Mat& grey, const Homography& frame_from_teach,
                               const Polygon& teach_gesture_undistorted) {
  AppearancePatch out;
  if (grey.empty() || teach_gesture_undistorted.size() < 3) return out;
  cv::Size size;
  const cv::Matx33d patch_from_teach = PatchFromTeach(teach_gesture_undistorted, &size);
  const cv::Matx33d patch_from_frame = patch_from_teach * frame_from_teach.inv();
  cv::Mat warped;
  cv::warpPerspective(grey, warped, cv::Mat(patch_from_frame), size, cv::INTER_AREA,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  // Pixels that came from outside the frame are left out of the mask.
  cv::Mat inside;
  cv::warpPerspective(cv::Mat(grey.size(), CV_8U, cv::Scalar(255)), inside,
                      cv::Mat(patch_from_frame), size, cv::INTER_NEAREST, cv::BORDER_CONSTANT,
                      cv::Scalar(0));
  out.mask = cv::Mat::zeros(size, CV_8U);
  std::vector<cv::Point> px;
  for (const cv::Point2d& p : Apply(patch_from_teach, teach_gesture_undistorted)) {
    px.emplace_back(cvRound(p.x), cvRound(p.y));
  }
  cv::fillPoly(out.mask, std::vector<std::vector<cv::Point>>{px}, cv::Scalar(255));
  cv::bitwise_and(out.mask, inside, out.mask);
  warped.convertTo(out.patch, CV_32F);
  cv::GaussianBlur(out.patch, out.patch, cv::Size(3, 3), 0.8);
  return out;
}

double PatchNcc(const AppearancePatch& a, const AppearancePatch& b) {
  if (a.empty() || b.empty() || a.patch.size() != b.patch.size()) return -1.0;
  cv::Mat mask;
  cv::bitwise_and(a.mask, b.mask, mask);
  const int n = cv::countNonZero(mask);
  if (n < 16) return -1.0;
  cv::Scalar ma, sa, mb, sb;
  cv::meanStdDev(a.patch, ma, sa, mask);
  cv::meanStdDev(b.patch, mb, sb, mask);
  if (sa[0] < 1e-3 || sb[0] < 1e-3) return -1.0;
  cv::Mat da = a.patch - ma[0], db = b.patch - mb[0];
  cv::Mat prod = da.mul(db);
  const double cov = cv::mean(prod, mask)[0];
  return cov / (sa[0] * sb[0]);
}

namespace {

// A region's mean grey level over the verified one's at least this factor either way is a
// photometric change (the appearance bridge).
constexpr double kPhotometricChange = 1.2;

// Mean grey of `a` over that of `b`, over their common mask (1 when either is empty or dark).
double PatchMeanRatio(const AppearancePatch& a, const AppearancePatch& b) {
  if (a.empty() || b.empty() || a.patch.size() != b.patch.size()) return 1.0;
  cv::Mat mask;
  cv::bitwise_and(a.mask, b.mask, mask);
  if (cv::countNonZero(mask) < 16) return 1.0;
  const double ma = cv::mean(a.patch, mask)[0], mb = cv::mean(b.patch, mask)[0];
  return ma > 1.0 && mb > 1.0 ? ma / mb : 1.0;
}

// Local contrast normalisation of a patch (kPatchSide px): each pixel minus the mean of a
// kPatchNormaliseWindow window, over the window's standard deviation (floored).
constexpr int kPatchNormaliseWindow = 7;
AppearancePatch NormalisedPatch(const AppearancePatch& a) {
  AppearancePatch out;
  if (a.empty()) return out;
  cv::Mat mean, sd;
  LocalMeanAndStdDev(a.patch, kPatchNormaliseWindow, &mean, &sd);
  out.patch = (a.patch - mean) / sd;
  out.mask = a.mask;
  return out;
}

}  // namespace

namespace tracking_internal {

cv::Rect ClippedBox(const Polygon& polygon, const cv::Size& size) {
  const cv::Rect2d b = BoundingBox(polygon);
  cv::Rect r(cvRound(b.x), cvRound(b.y), cvRound(b.width), cvRound(b.height));
  return r & cv::Rect(0, 0, size.width, size.height);
}

double RectIoU(const cv::Rect& a, const cv::Rect& b) {
  const double i = (a & b).area();
  const double u = a.area() + b.area() - i;
  return u > 0 ? i / u : 0.0;
}

}  // namespace tracking_internal

using tracking_internal::Corners;
using tracking_internal::FlowPoints;
using tracking_internal::TopUpRing;

void SeedTrack(Track* track, const TrackFrame& frame, const CameraCalibration& camera,
               const Homography& frame_from_teach, const TrackOptions& options) {
  track->frame = frame;
  track->frame.image.release();  // a track keeps its own grey copy, not the caller's frame
  track->frame_from_teach = frame_from_teach;
  const Polygon polygon =
      DistortPoints(camera, Apply(frame_from_teach, track->teach_gesture_undistorted));
  track->points = Corners(frame.grey, polygon, options.max_points, options.seed_inset);
  track->appearance = WarpAppearance(frame.grey, frame_from_teach, track->teach_gesture_undistorted);
  track->previous_appearance = track->appearance;
  track->appearance_ok_ns = frame.timestamp_ns;
  BackendFor(options.method).Seed(track, frame, polygon, camera, frame_from_teach, options);
  track->verified_ns = frame.timestamp_ns;
  track->frames_since_verified = 0;
}

void AdvanceTrack(Track* track, const TrackPrediction& prediction, const TrackFrame& current,
                  const TrackOptions& options) {
  track->frame = current;
  track->frame.image.release();
  track->frame_from_teach = prediction.frame_from_teach;
  track->points = prediction.points;
  track->ring = prediction.ring;
  if (!prediction.appearance.empty()) track->previous_appearance = prediction.appearance;
  if (!prediction.bridged) track->appearance_ok_ns = current.timestamp_ns;
  ++track->frames_since_verified;
  BackendFor(options.method).Advance(track, prediction, current, options);
}

// The weight of the newest displacement in the velocity estimate (ObserveMotion): an average
// over about two steps, so that one noisy step does not throw the next frame's prior.
constexpr double kMotionSmoothing = 0.5;

void ObserveMotion(ImageMotion* m, const cv::Point2d& centre, double size, int64_t ns,
                   const TrackOptions& options) {
  const double dt = (ns - m->ns) * 1e-9;
  if (!m->known || !(dt > 0.0) || dt > options.max_step_s || !(size > 0.0)) {
    if (m->known && dt == 0.0) return;  // the same frame again
    *m = ImageMotion();
    m->known = size > 0.0;
    m->centre = centre;
    m->size = size;
    m->ns = ns;
    return;
  }
  const cv::Point2d v = (centre - m->centre) / dt;
  const double rate = std::log(size / m->size) / dt;
  if (m->has_velocity) {
    m->velocity_px_s = kMotionSmoothing * v + (1.0 - kMotionSmoothing) * m->velocity_px_s;
    m->log_scale_per_s = kMotionSmoothing * rate + (1.0 - kMotionSmoothing) * m->log_scale_per_s;
  } else {
    m->velocity_px_s = v;
    m->log_scale_per_s = rate;
    m->has_velocity = true;
  }
  m->centre = centre;
  m->size = size;
  m->ns = ns;
}

std::vector<cv::Point2f> PredictPoints(const ImageMotion& m, const std::vector<cv::Point2f>& points,
                                       double dt_s) {
  if (!m.has_velocity || !(dt_s > 0.0)) return {};
  const double s = std::exp(m.log_scale_per_s * dt_s);
  const cv::Point2d shift = m.velocity_px_s * dt_s;
  std::vector<cv::Point2f> out;
  out.reserve(points.size());
  for (const cv::Point2f& q : points) {
    const cv::Point2d moved = m.centre + s * (cv::Point2d(q.x, q.y) - m.centre) + shift;
    out.emplace_back(static_cast<float>(moved.x), static_cast<float>(moved.y));
  }
  return out;
}

double DecayedConfidence(const Track& track, int64_t now_ns, const TrackOptions& options) {
  const double age_s = (static_cast<double>(now_ns) - static_cast<double>(track.verified_ns)) * 1e-9;
  return track.verified_confidence *
         std::pow(0.5, std::max(0.0, age_s) / options.confidence_half_life_s);
}

TrackPrediction PredictTrack(Track& track, const TrackFrame& current, const CameraCalibration& camera,
                             int frame_width, int frame_height, const TrackOptions& options,
                             NormalisedFrames* normalised) {
  TrackPrediction p;
  std::ostringstream why;
  const TrackFrame& previous = track.frame;
  p.step_s = (current.timestamp_ns - previous.timestamp_ns) * 1e-9;
  if (previous.empty() || previous.grey.size() != current.grey.size()) {
    p.reason = "no previous frame of this size";
    p.check = "previous_frame";
    return p;
  }
  const TrackBackend& backend = BackendOf(track, options);
  Homography step = Homography::eye();
  if (!backend.Move(track, current, camera, frame_width, frame_height, options, normalised, &p,
                    &step)) {
    p.check = "motion";
    return p;
  }
  p.frame_from_teach = step * track.frame_from_teach;
  const double s = SymmetricScale(step, Centroid(Apply(track.frame_from_teach,
                                                       track.teach_gesture_undistorted)));
  const double step_s = (current.timestamp_ns - previous.timestamp_ns) * 1e-9;
  const double max_scale =
      std::pow(options.max_step_scale, std::max(1.0, step_s / kNominalFrameS));
  if (!(s <= max_scale)) {
    why << "scale changed " << s << "x in " << step_s << " s (at most " << max_scale << "x)";
    p.reason = why.str();
    p.check = "step_scale";
    return p;
  }
  // The shape checks of reasoning on the tracked region, looser in area and without the depth and
  // stretch limits of a verification (a track's motion model is a similarity by default).
  HomographySanityOptions sanity;
  sanity.min_area_ratio = 1.0 / 64.0;
  sanity.max_area_ratio = 64.0;
  sanity.max_depth_ratio = 0.0;
  sanity.max_anisotropy = 0.0;
  const std::string bad = HomographyDegeneracy(p.frame_from_teach, track.teach_gesture_undistorted,
                                               frame_width, frame_height, sanity);
  if (!bad.empty()) {
    p.reason = "tracked region: " + bad;
    p.check = "shape";
    return p;
  }
  p.polygon = DistortPoints(camera, Apply(p.frame_from_teach, track.teach_gesture_undistorted));
  p.geometry_ok = true;
  // How much of the ring moved with the region over the last K to 2K frames
  // (K = bridge_motion_frames): each corner keeps two anchors, where it would be in the teach
  // view had it moved with the region since then, each re-anchored every 2K frames, K apart.
  // Since the anchors slide, a region that moved and then stopped with its surroundings (a
  // track slipped onto the scene) shows no contrast after 2K frames.
  const int k = options.bridge_motion_frames;
  int explained = 0;
  for (const RingPoint& r : p.ring) {
    if (r.age < k) continue;
    ++p.ring_aged;
    const int anchor = r.age % (2 * k) >= k ? 0 : 1;
    const cv::Point2d with_region = Apply(p.frame_from_teach, r.teach[anchor]);
    const cv::Point2d seen = UndistortPoint(camera, cv::Point2d(r.at.x, r.at.y));
    if (cv::norm(with_region - seen) <= kRingExplainedPx) ++explained;
  }
  p.ring_explained = p.ring_aged > 0 ? static_cast<double>(explained) / p.ring_aged : 1.0;
  p.ring_moving_with = explained;
  if (backend.HasBridge() && options.bridge_max_s > 0.0) {
    const Homography teach_from_frame = p.frame_from_teach.inv();
    for (RingPoint& r : p.ring) {
      for (int i = 0; i < 2; ++i) {
        if ((r.age + i * k) % (2 * k) == 0) {
          r.teach[i] = Apply(teach_from_frame, UndistortPoint(camera, cv::Point2d(r.at.x, r.at.y)));
        }
      }
    }
    TopUpRing(&p.ring, current.grey, p.polygon, camera, p.frame_from_teach, options);
  }
  // Appearance against the last verified detection, or the bridge.
  if (!track.appearance.empty()) {
    p.appearance = WarpAppearance(current.grey, p.frame_from_teach, track.teach_gesture_undistorted);
    p.ncc = PatchNcc(p.appearance, track.appearance);
    if (p.ncc < options.min_ncc) {
      why << "appearance NCC " << p.ncc << " < " << options.min_ncc;
      if (options.bridge_max_s <= 0.0 || !backend.HasBridge()) {
        p.reason = why.str();
        p.check = "appearance";
        return p;
      }
      const double since_s = (current.timestamp_ns - track.appearance_ok_ns) * 1e-9;
      p.ncc_previous = PatchNcc(p.appearance, track.previous_appearance);
      const double brightness = PatchMeanRatio(p.appearance, track.appearance);
      p.ncc_normalised = PatchNcc(NormalisedPatch(p.appearance), NormalisedPatch(track.appearance));
      std::ostringstream evidence;
      if (std::abs(std::log(brightness)) >= std::log(kPhotometricChange)) {
        evidence << "brightness " << brightness << "x";
      } else if (p.ncc_normalised >= options.bridge_min_ncc_normalised) {
        evidence << "contrast-normalised NCC " << p.ncc_normalised;
      }
      p.photometric = evidence.str();
      if (since_s > options.bridge_max_s) {
        why << ", and " << since_s << " s since it matched (bridge " << options.bridge_max_s << " s)";
      } else if (p.photometric.empty()) {
        why << ", and nothing shows a photometric change (brightness " << brightness
            << "x, NCC of the contrast-normalised patches " << p.ncc_normalised << ")";
      } else if (p.ncc_previous < options.bridge_min_ncc_previous) {
        why << ", and " << p.ncc_previous << " against the previous frame";
      } else if (p.ring_aged < options.bridge_min_ring_points) {
        why << ", and " << p.ring_aged << " ring corner(s) tracked " << k << " frames (< "
            << options.bridge_min_ring_points << ")";
      } else if (p.ring_explained > options.bridge_max_ring_explained) {
        why << ", and " << p.ring_moving_with << " of " << p.ring_aged
            << " ring corners move with the region";
      } else {
        p.bridged = true;
      }
      if (!p.bridged) {
        p.reason = why.str();
        p.check = "appearance";
        return p;
      }
    }
    // Continuity: nor may it have changed at once since the track's previous frame (a box
    // tracker's box sliding onto the scene still matches a plain verified patch; issue 30,
    // session 20). The bridge carries a change it explains, and decides on its own bar.
    if (!p.bridged && !track.previous_appearance.empty()) {
      p.ncc_previous = PatchNcc(p.appearance, track.previous_appearance);
      if (p.ncc_previous < options.min_ncc) {
        why << "appearance NCC " << p.ncc_previous << " against the track's previous frame < "
            << options.min_ncc << ": the region changed at once";
        p.reason = why.str();
        p.check = "appearance";
        return p;
      }
    }
  }
  const double gap_s = (current.timestamp_ns - track.verified_ns) * 1e-9;
  if (track.frames_since_verified + 1 > options.max_frames || gap_s > options.max_gap_s) {
    why << "unverified for " << track.frames_since_verified + 1 << " frame(s), " << gap_s << " s";
    p.reason = why.str();
    p.check = "unverified";
    return p;
  }
  p.confidence = DecayedConfidence(track, current.timestamp_ns, options);
  p.ok = true;
  return p;
}

}  // namespace reacq
