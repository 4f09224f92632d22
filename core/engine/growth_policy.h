// Stage 7 of Detect: the growth policy, which decides whether a reacquired detection becomes a
// new view of its object and cuts that view from the frame (paper Sec. 3.4, ALGORITHM.md "Model
// augmentation"), and keeps the static-scene keyframes it reads.
//
// Which rule lives here, in the order it runs: the guided guards (the region agrees with the
// track's, the track's own scale change, the chain's identity at the drift guards, and the
// guided h_min, frame gap, inliers and t_c that replace the global ones), then
// DecideAugmentation (the drift guards, h_min against every matching view, d_min or the frame
// gap, the view cap and which view a full model replaces), then the cut: the region's keypoints,
// less those the static-scene keyframes showed at the same place while the object was elsewhere,
// at least min_model_keypoints of them; and the new view's geometry (its gesture,
// teach_from_view, scale).
// A tracked result never reaches it: only reacquired detections grow a model.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/engine/frame.h"
#include "core/engine/options.h"
#include "core/engine/track_manager.h"
#include "core/features/features.h"
#include "core/model/model.h"
#include "core/reasoning/reasoning.h"

namespace reacq {

// A view of the frame's `selected` features (observed px; their undistorted copies through
// `camera`), stamped with the frame's time, camera and pose, with no id and no gesture: Teach and
// the growth policy set those (the user's gesture, or the reconstituted polygon).
View CutView(const Frame& frame, const FeatureSet& selected, const CameraCalibration& camera);

// A view to add to an object, and the one it replaces (index >= 1; -1 for none).
struct ProposedView {
  View view;  // id set to the object's next view id
  int replace_view_index = -1;
  std::string reason;
};

// What the policy reads of the frame besides the detection.
struct GrowthContext {
  const Frame* frame = nullptr;
  const CameraCalibration* camera = nullptr;
  const FeatureSet* features = nullptr;
  const std::vector<ViewHypothesis>* hypotheses = nullptr;  // the frame's, every object
  const std::map<int64_t, TrackPrediction>* predictions = nullptr;
  const CameraTracks* tracks = nullptr;  // the camera's state; null without tracking
};

// The view `detection` (reacquired, of `object`) adds, or nullopt (the reason is logged).
// `frames_since_last_view` counts the frames since the object's last view (the frame-gap guard).
std::optional<ProposedView> ProposeView(const Object& object, const Detection& detection,
                                        int64_t frames_since_last_view, const GrowthContext& ctx,
                                        const EngineOptions& options);

// After a view was added from this camera: the track's own scale change starts again.
void ViewAddedOnCamera(CameraTracks* tracks, int64_t object_id);

// The frame becomes one of the camera's static-scene keyframes when it verified an object and
// the last keyframe is new_view_static_spacing_s old (a clock that went back starts afresh).
// Takes the frame's features.
void RecordStaticKeyframe(CameraTracks* tracks, const Frame& frame,
                          const std::vector<Detection>& detections, FeatureSet features,
                          const EngineOptions& options);

}  // namespace reacq
