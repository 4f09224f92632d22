// SIFT keypoints and descriptors of a frame (paper Sec. 3.1), and the keypoints inside a
// gesture polygon. Descriptors are kept as 8-bit SIFT values (OpenCV's SIFT output is integral
// in [0, 255]), 128 bytes per keypoint; matching uses their L2-normalised float form.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"
#include "core/geometry/polygon.h"

namespace reacq {

constexpr int kDescriptorSize = 128;

struct FeatureOptions {
  // Keypoints kept per frame, the strongest (SIFT response); 0 = all. Bounds the cost of
  // matching a frame and, since a view is a frame's keypoints inside a gesture, of every view.
  int max_features = 8000;
  // Keypoints kept per view (KeypointsInPolygon), the strongest; 0 = all.
  int max_view_keypoints = 4000;
  // Frames whose longer side is above this many px are downscaled to it (area interpolation)
  // before SIFT, and keypoint positions and sizes reported in the frame's own pixels: SIFT's
  // scale space costs about 60 bytes per pixel (a 4096x4096 frame peaked at 3.9 GB), and a
  // working side of 1600 px bounds it to ~0.2 GB per extraction at a 4:3 frame. 0 = off.
  int max_working_side_px = 1600;
  int octave_layers = 3;            // SIFT scales per octave
  // SIFT DoG contrast threshold (lower = more keypoints; the paper's 0.04 is Paper()'s).
  double contrast_threshold = 0.02;
  double edge_threshold = 10.0;      // SIFT edge response threshold
  double sigma = 1.6;                // SIFT base blur
  Status Check() const;
};

struct FeatureSet {
  std::vector<cv::Point2d> points;  // keypoint positions, px, as observed (distorted)
  std::vector<float> scales;        // keypoint size, px (SIFT diameter)
  std::vector<float> responses;     // SIFT response (strength); may be empty (all equal)
  int max_view_keypoints = 0;       // from FeatureOptions; KeypointsInPolygon keeps at most this
  cv::Mat descriptors;              // N x 128, CV_8U
  int image_width = 0;
  int image_height = 0;
  int size() const { return static_cast<int>(points.size()); }
};

// Converts colour to grey, runs SIFT. An empty image is INVALID_ARGUMENT.
StatusOr<FeatureSet> ExtractFeatures(const cv::Mat& image, const FeatureOptions& options);

// Indices of the keypoints strictly inside `polygon`, in increasing order; at most
// features.max_view_keypoints of them (when > 0), the strongest by response.
std::vector<int> KeypointsInPolygon(const FeatureSet& features, const Polygon& polygon);
// The subset of `features` at `indices`, in that order.
FeatureSet SelectFeatures(const FeatureSet& features, const std::vector<int>& indices);

// For each of `candidates` (indices into `current`): whether `earlier`, another frame of the
// same camera at the same size, has a keypoint at the same place: within radius_px, of a size
// within 25% and with a descriptor of cosine similarity >= 0.9. On a camera that stood still
// these are the scene's keypoints, not those of an object that was elsewhere in `earlier`
// (AugmentationOptions::new_view_static_keyframes).
std::vector<bool> SeenAtTheSamePlace(const FeatureSet& current, const std::vector<int>& candidates,
                                     const FeatureSet& earlier, double radius_px);

// N x 128 float rows of unit L2 norm (a zero row stays zero).
cv::Mat NormalizeDescriptors(const cv::Mat& descriptors_u8);

// Decodes JPEG/PNG/... bytes; INVALID_ARGUMENT when undecodable or empty.
StatusOr<cv::Mat> DecodeImage(const std::string& bytes);

}  // namespace reacq
