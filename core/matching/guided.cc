#include "core/matching/guided.h"

#include "core/matching/simd.h"

#include <algorithm>
#include <cmath>

namespace reacq {
namespace {

// Exact integer dot products.
float DotU8(const uchar* a, const uchar* b, int n) { return static_cast<float>(simd::DotU8(a, b, n)); }

float NormU8(const uchar* a, int n) { return std::sqrt(DotU8(a, a, n)); }

}  // namespace

FrameGrid::FrameGrid(const std::vector<cv::Point2d>& points_undistorted,
                     const cv::Mat& descriptors_u8, double cell_px)
    : points_(points_undistorted), descriptors_(descriptors_u8), cell_(std::max(4.0, cell_px)) {
  norms_.resize(points_.size());
  for (size_t i = 0; i < points_.size(); ++i) {
    norms_[i] = NormU8(descriptors_.ptr<uchar>(static_cast<int>(i)), descriptors_.cols);
  }
  if (points_.empty()) return;
  double x1 = points_[0].x, y1 = points_[0].y;
  x0_ = x1;
  y0_ = y1;
  for (const cv::Point2d& p : points_) {
    x0_ = std::min(x0_, p.x);
    y0_ = std::min(y0_, p.y);
    x1 = std::max(x1, p.x);
    y1 = std::max(y1, p.y);
  }
  cols_ = std::max(1, static_cast<int>((x1 - x0_) / cell_) + 1);
  rows_ = std::max(1, static_cast<int>((y1 - y0_) / cell_) + 1);
  cells_.assign(static_cast<size_t>(cols_) * rows_, {});
  for (size_t i = 0; i < points_.size(); ++i) {
    const int cx = static_cast<int>((points_[i].x - x0_) / cell_);
    const int cy = static_cast<int>((points_[i].y - y0_) / cell_);
    cells_[static_cast<size_t>(cy) * cols_ + cx].push_back(static_cast<int>(i));
  }
}

void FrameGrid::Near(const cv::Point2d& at, double radius, std::vector<int>* out) const {
  out->clear();
  if (points_.empty() || !std::isfinite(at.x) || !std::isfinite(at.y)) return;
  const int cx0 = static_cast<int>(std::floor((at.x - radius - x0_) / cell_));
  const int cx1 = static_cast<int>(std::floor((at.x + radius - x0_) / cell_));
  const int cy0 = static_cast<int>(std::floor((at.y - radius - y0_) / cell_));
  const int cy1 = static_cast<int>(std::floor((at.y + radius - y0_) / cell_));
  for (int cy = std::max(0, cy0); cy <= std::min(rows_ - 1, cy1); ++cy) {
    for (int cx = std::max(0, cx0); cx <= std::min(cols_ - 1, cx1); ++cx) {
      for (int i : cells_[static_cast<size_t>(cy) * cols_ + cx]) {
        if (std::abs(points_[i].x - at.x) <= radius && std::abs(points_[i].y - at.y) <= radius) {
          out->push_back(i);
        }
      }
    }
  }
}

std::vector<Correspondence> MatchGuided(const cv::Mat& view_descriptors_u8,
                                        const std::vector<cv::Point2d>& predicted_undistorted,
                                        const FrameGrid& frame, const GuidedMatchOptions& options) {
  std::vector<Correspondence> out;
  std::vector<int> near;
  const int n = view_descriptors_u8.cols;
  for (int i = 0; i < view_descriptors_u8.rows && i < static_cast<int>(predicted_undistorted.size());
       ++i) {
    frame.Near(predicted_undistorted[i], options.radius_px, &near);
    if (near.empty()) continue;
    const uchar* v = view_descriptors_u8.ptr<uchar>(i);
    const float vn = NormU8(v, n);
    if (vn <= 0.f) continue;
    float best = -1.f, second = -1.f;
    int best_j = -1;
    for (int j : near) {
      const float fn = frame.norm(j);
      if (fn <= 0.f) continue;
      const float s = DotU8(v, frame.descriptors().ptr<uchar>(j), n) / (vn * fn);
      if (s > best) {
        second = best;
        best = s;
        best_j = j;
      } else if (s > second) {
        second = s;
      }
    }
    if (best_j < 0 || best < options.min_similarity) continue;
    if (!PassesRatioTest(best, second, second > -1.f, options.max_distance_ratio)) continue;
    out.push_back({i, best_j, best});
  }
  return out;
}

}  // namespace reacq
