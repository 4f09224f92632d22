// Model augmentation (paper Sec. 3.4, ALGORITHM.md "Model augmentation"): when to add a view
// from a positive detection, with the drift guards.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/model/model.h"
#include "core/reasoning/reasoning.h"

namespace reacq {

// The most earlier frames AugmentationOptions::new_view_static_keyframes may keep per camera.
inline constexpr int kMaxStaticKeyframes = 16;

struct AugmentationOptions {
  bool enabled = true;
  double h_min = 1.2;      // minimum symmetric scale change to every matching view
  double d_min_m = 0.5;    // minimum robot displacement from every view, m
  // When the robot pose is unknown (now or at a view) the distance test is skipped and at least
  // this many Detect frames must have passed since the object's last view was added.
  int min_frame_gap = 5;
  int min_inliers_for_new_view = 20;  // drift guard: inliers of the source hypothesis
  double t_c_augment = 0.2;           // drift guard: confidence of the source hypothesis
  int max_views = 32;                 // per model; when full, the most scale-redundant is replaced
  // Drift guard against learning a static camera's scene: the engine keeps, per camera with
  // tracks, this many earlier frames' keypoints with where each object was verified in them (one
  // frame every new_view_static_spacing_s). A new view drops the keypoints that one of those
  // frames, taken while the object was verified elsewhere (bounding boxes apart), shows at the
  // same place (within new_view_static_radius_px, similar size and descriptor): they belong to
  // the scene behind, not to the object, which has moved since. A moving camera rarely sees a
  // keypoint at the same pixel again, so there it drops next to nothing. 0 = off.
  int new_view_static_keyframes = 8;
  double new_view_static_spacing_s = 1.0;
  double new_view_static_radius_px = 1.5;
  Status Check() const;
};

struct AugmentationDecision {
  bool add = false;
  std::string reason;          // why (or why not), for logs
  double h_min = 0.0;
  std::optional<double> d_min_m;  // unset when a pose was unknown
  int replace_view_index = -1;  // >= 1 when the model is full and this view is replaced
};

// `matching` are this object's sane hypotheses in this frame (confidence >= t_c); `best` the one
// reported. `frames_since_last_view` counts Detect calls since a view was last added to the
// object (or since teach).
AugmentationDecision DecideAugmentation(const Object& object,
                                        const std::vector<ViewHypothesis>& matching,
                                        const ViewHypothesis& best,
                                        const std::optional<Pose6D>& robot_pose,
                                        int64_t frames_since_last_view,
                                        const AugmentationOptions& options);

// The view (index >= 1; the teach view is never replaced) whose scale_to_teach is closest, in
// log scale, to another view's. -1 when the object has fewer than 2 views.
int MostScaleRedundantView(const Object& object);

}  // namespace reacq
