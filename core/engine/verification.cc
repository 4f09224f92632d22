#include "core/engine/verification.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"
#include "core/tracking/track.h"

namespace reacq {

namespace {

// What the checks after the estimator read.
struct Estimate {
  RansacReport report;
  std::vector<cv::Point2d> view_points;   // undistorted, one per correspondence
  std::vector<cv::Point2d> frame_points;  // observed px, one per correspondence
  double confidence = 0.0;
  double anisotropy = 1.0;
};

Verdict Refuse(const char* check, std::string reason) {
  Verdict v;
  v.check = check;
  v.reason = std::move(reason);
  return v;
}

}  // namespace

Verifier::Verifier(const FeatureSet& features, const std::vector<cv::Point2d>& frame_undistorted,
                   const CameraCalibration& camera, const EngineOptions& options)
    : features_(features),
      frame_undistorted_(frame_undistorted),
      camera_(camera),
      options_(options),
      global_ransac_(options.ransac),
      guided_ransac_(options.ransac) {
  guided_ransac_.simpler_model_fraction = options.track.guided_simpler_model;
  guided_long_step_ransac_ = guided_ransac_;
  guided_long_step_ransac_.simpler_model_max_unexplained = kGuidedLongStepMaxUnexplained;
}

Verdict Verifier::Verify(const Object& o, int vi, const std::vector<Correspondence>& corr,
                         bool guided, bool long_step) const {
  const View& view = o.views[vi];
  const ConfidenceOptions& copt = options_.confidence;
  const int num_corr = static_cast<int>(corr.size());

  // view_can_reach_t_c. A view too poor for a model (a trackable-only teach) is never verified
  // from; and inliers are a subset of the correspondences and the confidence grows with them, so
  // a view whose correspondences could not reach t_c even if all were inliers is skipped.
  if (view.num_keypoints() < options_.min_model_keypoints) {
    return Refuse("view_can_reach_t_c", "the view holds too few keypoints for a model");
  }
  if (num_corr < options_.min_correspondences) {
    return Refuse("view_can_reach_t_c", std::to_string(num_corr) + " correspondences");
  }
  if (Confidence(num_corr, view.num_keypoints(), copt.alpha, copt.max_view_size) < copt.t_c) {
    return Refuse("view_can_reach_t_c", "t_c unreachable with every correspondence an inlier");
  }

  // estimator.
  Estimate e;
  std::vector<cv::Point2d> frame_undistorted;
  for (const Correspondence& c : corr) {
    e.view_points.push_back(view.points_undistorted[c.view_index]);
    frame_undistorted.push_back(frame_undistorted_[c.frame_index]);
    e.frame_points.push_back(features_.points[c.frame_index]);
  }
  e.report = EstimateHomographyRansac(e.view_points, frame_undistorted, e.frame_points, camera_,
                                      !guided     ? global_ransac_
                                      : long_step ? guided_long_step_ransac_
                                                  : guided_ransac_);
  if (!e.report.success) return Refuse("estimator", "no homography");

  // min_inliers.
  if (e.report.num_inliers < options_.min_inliers) {
    return Refuse("min_inliers", std::to_string(e.report.num_inliers) + " inliers");
  }

  // distinct_inliers: SIFT repeats a keypoint once per orientation, and a homography through 4
  // frame points fits any 4 view points.
  if (const int bar = options_.min_distinct_inliers; bar > 0) {
    const int in_frame =
        CountDistinctPoints(e.frame_points, e.report.inlier_mask, kSameLocationPx, bar);
    const int in_view = in_frame < bar ? in_frame
                                       : CountDistinctPoints(e.view_points, e.report.inlier_mask,
                                                             kSameLocationPx, bar);
    if (std::min(in_frame, in_view) < bar) {
      return Refuse("distinct_inliers",
                    std::to_string(e.report.num_inliers) + " inliers at " +
                        std::to_string(std::min(in_frame, in_view)) + " distinct " +
                        (in_frame < bar ? "frame locations" : "view locations") + " (" +
                        std::to_string(bar) + " needed)");
    }
  }

  // confidence.
  e.confidence =
      Confidence(e.report.num_inliers, view.num_keypoints(), copt.alpha, copt.max_view_size);
  if (e.confidence < copt.t_c) return Refuse("confidence", "below t_c");

  // degeneracy.
  if (std::string why = HomographyDegeneracy(e.report.frame_from_view,
                                             view.teach_gesture_undistorted, features_.image_width,
                                             features_.image_height, options_.reasoning.sanity);
      !why.empty()) {
    return Refuse("degeneracy", std::move(why));
  }

  // weak_evidence.
  e.anisotropy =
      Anisotropy(e.report.frame_from_view, Centroid(ConvexHull(view.teach_gesture_undistorted)));
  if (std::string weak = WeakEvidenceFailure(e.confidence, e.report.num_inliers, num_corr,
                                             e.anisotropy, options_.reasoning);
      !weak.empty()) {
    return Refuse("weak_evidence", std::move(weak));
  }

  Verdict v;
  ViewHypothesis& h = v.hypothesis.emplace();
  h.object_id = o.id;
  h.view_index = vi;
  h.view_id = view.id;
  h.frame_from_view = e.report.frame_from_view;
  h.confidence = e.confidence;
  h.num_inliers = e.report.num_inliers;
  h.num_matches = num_corr;
  h.polygon =
      DistortPoints(camera_, Apply(e.report.frame_from_view, view.teach_gesture_undistorted));
  h.guided = guided;
  h.anisotropy = e.anisotropy;
  return v;
}

std::optional<ViewHypothesis> Verifier::operator()(const Object& object, int view_index,
                                                   const std::vector<Correspondence>& corr,
                                                   bool guided, bool long_step) const {
  Verdict v = Verify(object, view_index, corr, guided, long_step);
  // The pre-check and the estimator refuse most views of a crowded database on every frame: only
  // the refusals of an estimate are worth a line.
  if (!v.hypothesis && v.check != "view_can_reach_t_c" && v.check != "estimator") {
    spdlog::debug("detect: object {} view {} rejected{} ({}): {}", object.id,
                  object.views[view_index].id, guided ? " (guided)" : "", v.check, v.reason);
  }
  return std::move(v.hypothesis);
}

}  // namespace reacq
