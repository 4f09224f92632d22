// Seeded RANSAC homography (paper Alg. 1) with the distortion-aware inlier test, a refit on the
// inliers, and sanity checks on the result.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera/camera.h"
#include "core/common/status.h"
#include "core/geometry/polygon.h"

namespace reacq {

using Homography = cv::Matx33d;

struct RansacOptions {
  int num_iterations = 600;          // N: hypotheses drawn
  double inlier_threshold_px = 10.0;  // t_d: max distance of a re-distorted projection, px
  uint64_t seed = 0;                 // same input + seed = bit-identical output
  int refit_rounds = 3;              // least-squares refits on the inliers (each re-selects them)
  // The refits fit only the inliers within this distance (px), when at least 8 are, so that the
  // loose t_d (parallax tolerance) does not blur the final homography; inliers and confidence
  // are still counted at t_d.
  double refit_threshold_px = 3.0;
  // Model selection after the refit: the simplest of similarity, affine and homography whose
  // count of inliers within refit_threshold_px is at least this fraction of the homography's is
  // reported. A homography fitted on a small or curved patch (a bottle label) extrapolates the
  // gesture badly; a lower-order model does not, and costs nothing where the homography is
  // really needed (a plane seen obliquely). 0 = always the homography (the paper's rule).
  double simpler_model_fraction = 0.0;
  // ... and leaves at most this many of the homography's tight inliers unexplained, whatever the
  // fraction (-1 = no such cap): 10% of a small car's 20 inliers is 2, within chance, but 10% of
  // a close object's 700 is a perspective the simpler model cannot follow (the guided
  // verifications of long steps, kGuidedLongStepS).
  int simpler_model_max_unexplained = -1;
  Status Check() const;
};

// For tests: RANSAC's hypothesis scoring uses AVX-512 (same results bit for bit) where the CPU
// has it, unless this is called with false. Returns whether the CPU has the vector path.
bool AllowVectorRansacScoringForTesting(bool allowed);

struct RansacReport {
  bool success = false;
  int num_trials = 0;
  Homography frame_from_view = Homography::eye();  // maps undistorted view px to undistorted frame px
  std::vector<char> inlier_mask;  // one per correspondence
  int num_inliers = 0;
  double mean_error_px = 0.0;  // over inliers
  int model_dof = 8;           // 4 similarity, 6 affine, 8 homography
};

// `view_points` are undistorted view points; `frame_points_undistorted` the matched frame points
// undistorted with `frame_camera`; `frame_points` the same points as observed (distorted). The
// inlier test projects each view point, re-distorts it with `frame_camera` and compares with the
// observed frame point. Needs at least 4 correspondences.
RansacReport EstimateHomographyRansac(const std::vector<cv::Point2d>& view_points,
                                      const std::vector<cv::Point2d>& frame_points_undistorted,
                                      const std::vector<cv::Point2d>& frame_points,
                                      const CameraCalibration& frame_camera,
                                      const RansacOptions& options);

// Least-squares homography (normalised DLT) from n >= 4 correspondences; false if degenerate.
bool FitHomography(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
                   Homography* to_from);

// The homography through exactly four correspondences, closed form (each quadrilateral mapped to
// the projective basis): the RANSAC hypothesis solver, about fifty times cheaper than the DLT's
// eigen decomposition. False when three of either four points are (nearly) collinear.
bool HomographyFromFourPoints(const cv::Point2d from[4], const cv::Point2d to[4],
                              Homography* to_from);

// Least-squares affine (n >= 3) and similarity (n >= 2) fits, as homographies.
bool FitAffine(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
               Homography* to_from);
bool FitSimilarity(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
                   Homography* to_from);

cv::Point2d Apply(const Homography& h, const cv::Point2d& p);
Polygon Apply(const Homography& h, const Polygon& polygon);
// Symmetric linear scale change implied by h: max(s, 1/s), s = sqrt(|det| of the upper-left 2x2
// after normalising h(2,2) = 1), evaluated at `at` (the local Jacobian, which is exact for an
// affine h and the right local measure for a projective one).
double SymmetricScale(const Homography& h, const cv::Point2d& at);
double LinearScale(const Homography& h, const cv::Point2d& at);

struct HomographySanityOptions {
  double min_area_ratio = 1.0 / 16.0;    // projected area / view area
  double max_area_ratio = 16.0;
  double min_inside_fraction = 0.5;      // of the projected polygon's area inside the frame
  // Perspective limit: max / min over the gesture hull of the homography's denominator w =
  // h20 x + h21 y + h22, the ratio of depths across a plane between the two cameras (the local
  // linear scale varies as w^-1.5). A genuine plane seen at 60 degrees (Oxford graf 1 -> 6) has
  // 1.22 across the central half of the image; a homography fitted on a few inliers of a small
  // patch can blow the gesture up into a sliver (2.5 = the far side of the gesture 2.5 times as
  // far as its near side: a gesture as large as its distance seen at 60 degrees). 0 = no limit
  // (ALGORITHM.md's checks, the paper preset; 2.5 is the product's, docs/TUNING.md).
  double max_depth_ratio = 2.5;
  // Affine limit: the ratio of the homography's local stretch in two directions (the singular
  // values of its Jacobian) at the centroid of the gesture hull (perspective, which makes it vary
  // across the gesture, is the depth ratio's business). A plane turned by theta
  // between view and frame is stretched 1/cos(theta) across the turn: 2 at Oxford graf's 60
  // degrees, 4 at 75 degrees, past where SIFT descriptors still match (they are not affine
  // invariant). A fit on chance correspondences in a crowded database shears the gesture into a
  // sliver with corner angles of 7-36 degrees (issue 11's cross-detections). 0 = no limit.
  double max_anisotropy = 4.5;
  Status Check() const;
};

// The anisotropy (ratio of the singular values of the 2x2 Jacobian) of `frame_from_view` at a
// view point, or +inf where the Jacobian is singular or the point maps to infinity.
double Anisotropy(const Homography& frame_from_view, const cv::Point2d& p);

// The number of distinct locations among the points selected by `mask` (all when empty): a
// point within `tolerance_px` of one already counted is the same location. Counting stops at
// `stop_at` (> 0) since callers only compare with a bar. SIFT gives one location several
// keypoints (one per dominant orientation), and several view keypoints may share a frame
// keypoint as their nearest neighbour: inliers at one location are one piece of evidence.
int CountDistinctPoints(const std::vector<cv::Point2d>& points, const std::vector<char>& mask,
                        double tolerance_px, int stop_at);

// Rejects degenerate hypotheses: the projection of the view gesture's convex hull must stay
// convex with the same orientation (no fold, no reflection, nothing behind the camera), its area
// ratio to the view's must be within limits, its depth ratio (perspective) below the limit, and
// most of it must be inside the frame.
// Returns an empty string when sane, else the reason.
std::string HomographyDegeneracy(const Homography& frame_from_view, const Polygon& view_gesture,
                                 int frame_width, int frame_height,
                                 const HomographySanityOptions& options);

}  // namespace reacq
