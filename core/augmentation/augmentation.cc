#include "core/augmentation/augmentation.h"

#include <cmath>
#include <limits>
#include <sstream>

namespace reacq {

Status AugmentationOptions::Check() const {
  if (!(h_min >= 1.0) || !std::isfinite(h_min)) {
    std::ostringstream m;
    m << "augmentation.h_min = " << h_min << " must be >= 1 (a symmetric scale change)";
    return InvalidArgument(m.str());
  }
  if (!(d_min_m >= 0.0) || !std::isfinite(d_min_m)) {
    std::ostringstream m;
    m << "augmentation.d_min_m (d_min) = " << d_min_m << " must be >= 0";
    return InvalidArgument(m.str());
  }
  if (min_frame_gap < 0) {
    return InvalidArgument("augmentation.min_frame_gap = " + std::to_string(min_frame_gap) +
                           " must be >= 0");
  }
  if (min_inliers_for_new_view < 4) {
    return InvalidArgument("augmentation.min_inliers_for_new_view = " +
                           std::to_string(min_inliers_for_new_view) + " must be >= 4");
  }
  if (!(t_c_augment >= 0.0 && t_c_augment <= 1.0)) {
    std::ostringstream m;
    m << "augmentation.t_c_augment = " << t_c_augment << " must be in [0, 1]";
    return InvalidArgument(m.str());
  }
  if (new_view_static_keyframes < 0 || new_view_static_keyframes > kMaxStaticKeyframes) {
    return InvalidArgument("augmentation.new_view_static_keyframes = " +
                           std::to_string(new_view_static_keyframes) + " must be in [0, " +
                           std::to_string(kMaxStaticKeyframes) + "]");
  }
  if (!(new_view_static_spacing_s > 0.0) || !std::isfinite(new_view_static_spacing_s)) {
    std::ostringstream m;
    m << "augmentation.new_view_static_spacing_s = " << new_view_static_spacing_s
      << " must be > 0";
    return InvalidArgument(m.str());
  }
  if (!(new_view_static_radius_px >= 0.1 && new_view_static_radius_px <= 8.0)) {
    std::ostringstream m;
    m << "augmentation.new_view_static_radius_px = " << new_view_static_radius_px
      << " must be in [0.1, 8]";
    return InvalidArgument(m.str());
  }
  if (max_views < 1) {
    return InvalidArgument("augmentation.max_views = " + std::to_string(max_views) +
                           " must be >= 1");
  }
  return Status::Ok();
}

AugmentationDecision DecideAugmentation(const Object& object,
                                        const std::vector<ViewHypothesis>& matching,
                                        const ViewHypothesis& best,
                                        const std::optional<Pose6D>& robot_pose,
                                        int64_t frames_since_last_view,
                                        const AugmentationOptions& options) {
  AugmentationDecision d;
  std::ostringstream why;
  if (!options.enabled) {
    d.reason = "augmentation disabled";
    return d;
  }
  if (best.num_inliers < options.min_inliers_for_new_view) {
    why << "drift guard: " << best.num_inliers << " inliers < " << options.min_inliers_for_new_view;
    d.reason = why.str();
    return d;
  }
  if (best.confidence < options.t_c_augment) {
    why << "drift guard: confidence " << best.confidence << " < t_c_augment "
        << options.t_c_augment;
    d.reason = why.str();
    return d;
  }
  // h_min: the smallest scale change to any matching view, measured at that view's gesture.
  d.h_min = std::numeric_limits<double>::infinity();
  for (const ViewHypothesis& h : matching) {
    if (h.object_id != object.id || h.view_index < 0 ||
        h.view_index >= static_cast<int>(object.views.size())) {
      continue;
    }
    const View& v = object.views[h.view_index];
    const cv::Point2d at = Centroid(v.teach_gesture_undistorted);
    d.h_min = std::min(d.h_min, SymmetricScale(h.frame_from_view, at));
  }
  if (d.h_min < options.h_min) {
    why << "h_min " << d.h_min << " < " << options.h_min;
    d.reason = why.str();
    return d;
  }
  // d_min: distance to every view's robot position; skipped when any pose is unknown.
  bool poses_known = robot_pose.has_value();
  double dmin = std::numeric_limits<double>::infinity();
  for (const View& v : object.views) {
    if (!v.robot_pose) {
      poses_known = false;
      break;
    }
    if (robot_pose) dmin = std::min(dmin, DistanceM(*robot_pose, *v.robot_pose));
  }
  if (poses_known) {
    d.d_min_m = dmin;
    if (dmin < options.d_min_m) {
      why << "d_min " << dmin << " m < " << options.d_min_m << " m";
      d.reason = why.str();
      return d;
    }
  } else if (frames_since_last_view < options.min_frame_gap) {
    why << "pose unknown and only " << frames_since_last_view << " frame(s) since the last view (<"
        << options.min_frame_gap << ")";
    d.reason = why.str();
    return d;
  }
  if (static_cast<int>(object.views.size()) >= options.max_views) {
    d.replace_view_index = MostScaleRedundantView(object);
    if (d.replace_view_index < 1) {
      d.reason = "model full and no view can be replaced";
      return d;
    }
  }
  d.add = true;
  why << "h_min " << d.h_min;
  if (d.d_min_m) why << ", d_min " << *d.d_min_m << " m";
  if (d.replace_view_index >= 1) why << ", replacing view #" << d.replace_view_index;
  d.reason = why.str();
  return d;
}

int MostScaleRedundantView(const Object& object) {
  const int n = static_cast<int>(object.views.size());
  if (n < 2) return -1;
  int best = -1;
  double best_gap = std::numeric_limits<double>::infinity();
  for (int i = 1; i < n; ++i) {
    double gap = std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      gap = std::min(gap, std::abs(std::log(object.views[i].scale_to_teach) -
                                   std::log(object.views[j].scale_to_teach)));
    }
    if (gap < best_gap) {
      best_gap = gap;
      best = i;
    }
  }
  return best;
}

}  // namespace reacq
