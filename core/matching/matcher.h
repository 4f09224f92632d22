// View-to-frame correspondences (paper Sec. 3.2): for each view feature the single most similar
// frame feature by normalised dot product, kept when the similarity is >= s_min and, when the
// distinctiveness test is on, when it is clearly better than the second-best frame feature.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"

namespace reacq {

struct MatchOptions {
  double min_similarity = 0.9;  // s_min: minimum normalised dot product
  // Distinctiveness (Lowe's ratio test in L2 distance of unit descriptors): keep a match when
  // dist(best) <= max_distance_ratio * dist(second best). 1.0 = off (the paper's rule).
  double max_distance_ratio = 1.0;
  Status Check() const;
};

struct Correspondence {
  int view_index = 0;
  int frame_index = 0;
  float similarity = 0.f;
};

// Exhaustive matcher: `view_normalized` and `frame_normalized` are float rows of unit norm
// (see NormalizeDescriptors). At most one correspondence per view feature, in view order.
std::vector<Correspondence> MatchExhaustive(const cv::Mat& view_normalized,
                                            const cv::Mat& frame_normalized,
                                            const MatchOptions& options);

}  // namespace reacq
