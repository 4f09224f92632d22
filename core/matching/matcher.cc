#include "core/matching/matcher.h"

#include <algorithm>
#include <sstream>

#include <Eigen/Core>

namespace reacq {

Status MatchOptions::Check() const {
  if (!(min_similarity > 0.0 && min_similarity <= 1.0)) {
    std::ostringstream m;
    m << "matching.min_similarity (s_min) = " << min_similarity << " must be in (0, 1]";
    return InvalidArgument(m.str());
  }
  if (!(max_distance_ratio > 0.0 && max_distance_ratio <= 1.0)) {
    std::ostringstream m;
    m << "matching.max_distance_ratio (ratio) = " << max_distance_ratio
      << " must be in (0, 1] (1 = off)";
    return InvalidArgument(m.str());
  }
  return Status::Ok();
}

std::vector<Correspondence> MatchExhaustive(const cv::Mat& view_normalized,
                                            const cv::Mat& frame_normalized,
                                            const MatchOptions& options) {
  std::vector<Correspondence> out;
  const int m = view_normalized.rows;
  const int n = frame_normalized.rows;
  if (m == 0 || n == 0) return out;
  CV_Assert(view_normalized.type() == CV_32F && frame_normalized.type() == CV_32F);
  CV_Assert(view_normalized.cols == frame_normalized.cols);
  CV_Assert(view_normalized.isContinuous() && frame_normalized.isContinuous());
  using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int d = view_normalized.cols;
  Eigen::Map<const RowMatrix> frame(frame_normalized.ptr<float>(), n, d);
  const bool ratio_test = options.max_distance_ratio < 1.0;
  const double r2 = options.max_distance_ratio * options.max_distance_ratio;
  const float s_min = static_cast<float>(options.min_similarity);
  // Blocks of view rows keep the similarity matrix small (kBlock x n floats).
  constexpr int kBlock = 128;
  RowMatrix scores;
  for (int start = 0; start < m; start += kBlock) {
    const int rows = std::min(kBlock, m - start);
    Eigen::Map<const RowMatrix> view(view_normalized.ptr<float>(start), rows, d);
    scores.noalias() = view * frame.transpose();
    for (int r = 0; r < rows; ++r) {
      const float* s = scores.data() + static_cast<size_t>(r) * n;
      int best = -1;
      float s1 = -2.f, s2 = -2.f;
      for (int j = 0; j < n; ++j) {
        if (s[j] > s1) {
          s2 = s1;
          s1 = s[j];
          best = j;
        } else if (s[j] > s2) {
          s2 = s[j];
        }
      }
      if (best < 0 || s1 < s_min) continue;
      if (ratio_test && n > 1) {
        const double d1 = std::max(0.0, 2.0 - 2.0 * s1);
        const double d2 = std::max(0.0, 2.0 - 2.0 * s2);
        if (d1 > r2 * d2) continue;
      }
      out.push_back({start + r, best, s1});
    }
  }
  return out;
}

}  // namespace reacq
