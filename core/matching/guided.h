// Guided matching (ALGORITHM.md "Between reacquisitions"): where a track predicts the object,
// each view feature is matched only against the frame features near its predicted position,
// with a looser similarity bar than the global rule, which sees the whole frame. RANSAC then
// verifies the correspondences exactly as it verifies the global ones.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "core/matching/matcher.h"

namespace reacq {

// The frame's features bucketed on a grid, with their descriptor norms, built once per frame.
class FrameGrid {
 public:
  FrameGrid(const std::vector<cv::Point2d>& points_undistorted, const cv::Mat& descriptors_u8,
            double cell_px);
  // Frame feature indices in the cells overlapping the square of half-side `radius` at `at`.
  void Near(const cv::Point2d& at, double radius, std::vector<int>* out) const;
  const std::vector<cv::Point2d>& points() const { return points_; }
  const cv::Mat& descriptors() const { return descriptors_; }
  float norm(int i) const { return norms_[i]; }

 private:
  std::vector<cv::Point2d> points_;
  cv::Mat descriptors_;
  std::vector<float> norms_;
  double cell_ = 16.0;
  double x0_ = 0.0, y0_ = 0.0;
  int cols_ = 1, rows_ = 1;
  std::vector<std::vector<int>> cells_;
};

struct GuidedMatchOptions {
  double radius_px = 12.0;
  double min_similarity = 0.7;
  double max_distance_ratio = 0.95;  // among the candidates within the radius; 1 = off
};

// For each view feature i (descriptor row i of `view_descriptors_u8`) predicted at
// `predicted_undistorted[i]`: the most similar frame feature within the radius, kept when its
// similarity is >= min_similarity and distinct from the second best within the radius.
std::vector<Correspondence> MatchGuided(const cv::Mat& view_descriptors_u8,
                                        const std::vector<cv::Point2d>& predicted_undistorted,
                                        const FrameGrid& frame, const GuidedMatchOptions& options);

}  // namespace reacq
