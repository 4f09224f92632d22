// Multiple-view reasoning (paper Sec. 3.3): single-view hypotheses -> at most one detection per
// model, with degenerate homographies rejected and overlapping detections of two models
// resolved (ALGORITHM.md).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"

namespace reacq {

struct ConfidenceOptions {
  double alpha = 1.0 / 12.0;  // inlier-count discount: full weight from 1/alpha inliers on
  double t_c = 0.10;          // minimum single-view confidence to output a hypothesis
  // |v| in the confidence is capped at this many keypoints (0 = no cap, the paper's rule): a large
  // view (a whole facade) loses most of its keypoints to zoom or blur while its inliers still
  // prove the match; the proportion over a capped size keeps the meaning of "inlier share"
  // for the small views the paper had in mind.
  int max_view_size = 150;
  Status Check() const;
};

// c = (inliers / view_size) * min(alpha * inliers, 1)  (ALGORITHM.md step 5). With
// max_view_size > 0 both counts are capped at it first, so c stays a share in [0, 1].
double Confidence(int num_inliers, int view_size, double alpha, int max_view_size = 0);

// One view's hypothesis in one frame (output of single-view matching, Alg. 1).
struct ViewHypothesis {
  int64_t object_id = 0;
  int view_index = 0;  // index into the object's views
  int64_t view_id = 0;
  Homography frame_from_view = Homography::eye();  // undistorted px
  double confidence = 0.0;
  int num_inliers = 0;
  int num_matches = 0;
  Polygon polygon;  // reconstituted teach gesture in the frame, observed (distorted) px
  bool guided = false;  // from correspondences sought near a track's prediction
  double anisotropy = 1.0;  // of frame_from_view at the gesture's centroid
};

struct ReasoningOptions {
  double t_c_match = 0.10;  // minimum model confidence to report a detection
  // Two models' detections overlapping by at least this IoU (convex hulls) compete: the less
  // confident is dropped, unless both are at least `high_confidence`.
  double overlap_iou = 0.5;
  double high_confidence = 0.5;
  // Look-alikes (two copies of one box taught as two objects) must not swap ids from frame to
  // frame: the object reported at a place on the camera's previous frame keeps it against a
  // competitor unless the competitor is this many times more confident.
  double incumbent_margin = 1.25;
  // Weak evidence (issue 11): a hypothesis below `weak_confidence` must also have at least
  // `weak_min_inlier_ratio` of its correspondences among its inliers and an anisotropy (see
  // HomographySanityOptions::max_anisotropy) of at most `weak_max_anisotropy`. A few inliers
  // among many correspondences, fitted into a sheared region, is the signature of a patch of a
  // look-alike texture in a crowded database; 0 = no such test.
  double weak_confidence = 0.3;
  double weak_min_inlier_ratio = 0.3;
  double weak_max_anisotropy = 2.0;
  HomographySanityOptions sanity;
  Status Check() const;
};

// How a detection was obtained: verified by RANSAC on a view's correspondences (global or guided
// matching), or predicted by a short-term track and accepted by its failure test only.
enum class DetectionSource { kReacquired, kTracked };

struct Detection {
  int64_t object_id = 0;
  DetectionSource source = DetectionSource::kReacquired;
  bool guided = false;  // reacquired from guided correspondences
  // Tracked only: reported by the appearance bridge (TrackPrediction::bridged). The region no
  // longer matches the verified appearance; it is reported on its match with its previous frame,
  // a photometric change and its motion apart from its surroundings.
  bool bridged = false;
  std::string name;
  double confidence = 0.0;
  Polygon polygon;  // reconstituted teach gesture, observed px
  Homography frame_from_view = Homography::eye();
  Homography frame_from_teach = Homography::eye();
  int64_t view_id = 0;
  int view_index = 0;  // -1 for a tracked result
  int num_inliers = 0;
  int num_matches = 0;
  double anisotropy = 0.0;  // ViewHypothesis::anisotropy; 0 for a tracked result
};

// Why a verified hypothesis of `confidence`, `num_inliers` of `num_correspondences`, with the
// given anisotropy, fails the weak-evidence tests (ReasoningOptions::weak_*); "" when it passes
// (a hypothesis at or above weak_confidence always does).
std::string WeakEvidenceFailure(double confidence, int num_inliers, int num_correspondences,
                                double anisotropy, const ReasoningOptions& options);

// The most confident hypothesis of each object (ties: more inliers, then lower view index),
// kept when its confidence >= t_c_match. Input hypotheses must already be sane.
std::vector<ViewHypothesis> BestPerModel(const std::vector<ViewHypothesis>& hypotheses,
                                         const ReasoningOptions& options);

// A detection reported on a camera's previous frame (object and region).
struct ReportedRegion {
  int64_t object_id = 0;
  Polygon polygon;
};

// Drops the less confident of two detections of different objects that overlap by >=
// overlap_iou, unless both are >= high_confidence. A detection that continues one of
// `incumbents` (the same object at the same place, IoU >= overlap_iou) counts as
// incumbent_margin times more confident in that contest. Output sorted by confidence,
// descending.
std::vector<Detection> ResolveOverlaps(std::vector<Detection> detections,
                                       const ReasoningOptions& options,
                                       const std::vector<ReportedRegion>& incumbents = {});

}  // namespace reacq
