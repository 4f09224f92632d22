// Stage 3 of Detect: verification of one view's correspondences (ALGORITHM.md steps 4-6, the
// paper's Algorithm 1). A pipeline of small named checks in the manner of OpenCV's USAC: a cheap
// pre-check of the correspondences, the estimator (seeded RANSAC on undistorted points), then
// the checks of the estimate in a fixed order. The first check that fails names itself and says
// why; a hypothesis is what passes them all.
//
// Which rule lives here: every rule that decides whether a view's correspondences verify the
// object on this frame (min_model_keypoints for the view, min_correspondences, t_c, min_inliers,
// min_distinct_inliers, the degeneracy tests of HomographyDegeneracy, the weak-evidence tests of
// WeakEvidenceFailure). Guided verifications differ only in RANSAC's simpler-model rule.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/camera/camera.h"
#include "core/engine/options.h"
#include "core/features/features.h"
#include "core/matching/matcher.h"
#include "core/model/model.h"
#include "core/reasoning/reasoning.h"

namespace reacq {

// What the verification of one view's correspondences gave: a hypothesis, or the name of the
// check that refused it and why.
struct Verdict {
  std::optional<ViewHypothesis> hypothesis;
  std::string check;   // "" when verified; else e.g. "distinct_inliers"
  std::string reason;  // for logs
};

// The checks, in the order they run. Each name is what Verdict::check reports.
inline constexpr const char* kVerificationChecks[] = {
    "view_can_reach_t_c",  // before RANSAC: the view is a model, enough correspondences, t_c
                           // reachable
    "estimator",           // RANSAC found a homography
    "min_inliers",         // EngineOptions::min_inliers
    "distinct_inliers",    // EngineOptions::min_distinct_inliers, in the frame and in the view
    "confidence",          // ConfidenceOptions::t_c
    "degeneracy",          // HomographyDegeneracy (ReasoningOptions::sanity)
    "weak_evidence",       // WeakEvidenceFailure (ReasoningOptions::weak_*)
};

// Two keypoints this close (px) are one location for min_distinct_inliers: SIFT repeats a
// keypoint at the same sub-pixel position for each dominant orientation.
inline constexpr double kSameLocationPx = 1.0;

// The verifier of one frame: its features (observed px), the same points undistorted, and the
// camera. Thread-safe (const): global and guided matching verify in parallel with one.
class Verifier {
 public:
  // `features` and `frame_undistorted` must outlive the verifier.
  Verifier(const FeatureSet& features, const std::vector<cv::Point2d>& frame_undistorted,
           const CameraCalibration& camera, const EngineOptions& options);

  // Verifies view `view_index` of `object` from `correspondences` (view index -> frame index);
  // `guided` when they were sought near a track's prediction (logs, RANSAC's simpler model).
  // `long_step`: guided over a track's long step (kGuidedLongStepS: RANSAC's simpler model
  // leaves at most kGuidedLongStepMaxUnexplained tight inliers unexplained).
  Verdict Verify(const Object& object, int view_index,
                 const std::vector<Correspondence>& correspondences, bool guided,
                 bool long_step = false) const;

  // Verify's hypothesis alone; a refusal is logged at debug level with its check and reason.
  std::optional<ViewHypothesis> operator()(const Object& object, int view_index,
                                           const std::vector<Correspondence>& correspondences,
                                           bool guided, bool long_step = false) const;

 private:
  const FeatureSet& features_;
  const std::vector<cv::Point2d>& frame_undistorted_;
  CameraCalibration camera_;
  const EngineOptions& options_;
  RansacOptions global_ransac_;
  RansacOptions guided_ransac_;
  RansacOptions guided_long_step_ransac_;
};

}  // namespace reacq
