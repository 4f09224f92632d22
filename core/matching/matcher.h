// View-to-frame correspondences (paper Sec. 3.2): for each view feature the single most similar
// frame feature by normalised dot product, kept when the similarity is >= s_min and, when the
// distinctiveness test is on, when it is clearly better than the second-best frame feature.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/common/status.h"

namespace reacq {

struct MatchOptions {
  double min_similarity = 0.8;  // s_min: minimum normalised dot product (the paper: 0.9)
  // Distinctiveness (Lowe's ratio test in L2 distance of unit descriptors): keep a match when
  // dist(best) <= max_distance_ratio * dist(second best). 1.0 = off (the paper's rule).
  double max_distance_ratio = 0.85;
  Status Check() const;
};

struct Correspondence {
  int view_index = 0;
  int frame_index = 0;
  float similarity = 0.f;
};

// Lowe's distinctiveness test on unit descriptors, from the best and second-best similarities
// (|a - b|^2 = 2 - 2 s): dist(best) <= ratio * dist(second best), compared squared. Every matcher
// (exhaustive, index, guided) uses it, with one rule for a view feature that had a single
// candidate: `has_second` false passes. A ratio of 1 or more is the test off.
inline bool PassesRatioTest(float best, float second, bool has_second, double ratio) {
  if (ratio >= 1.0 || !has_second) return true;
  const double d1 = 2.0 - 2.0 * best;
  const double d2 = 2.0 - 2.0 * second;
  return !((d1 > 0.0 ? d1 : 0.0) > ratio * ratio * (d2 > 0.0 ? d2 : 0.0));
}

// Exhaustive matcher: `view_normalized` and `frame_normalized` are float rows of unit norm
// (see NormalizeDescriptors). At most one correspondence per view feature, in view order.
std::vector<Correspondence> MatchExhaustive(const cv::Mat& view_normalized,
                                            const cv::Mat& frame_normalized,
                                            const MatchOptions& options);

// 1 / ||d|| of a 128-byte SIFT row (exact integer sum of squares), 0 for a zero row.
float InverseNormU8(const uint8_t* descriptor);

// A frame's 8-bit descriptors prepared once for MatchExhaustiveU8: widened to 16 bits, with the
// inverse norm of each row (0 for a zero row).
class ExactFrame {
 public:
  explicit ExactFrame(const cv::Mat& frame_u8);  // N x 128 CV_8U
  int rows() const { return rows_; }

 private:
  friend std::vector<Correspondence> MatchExhaustiveU8(const cv::Mat&, const ExactFrame&,
                                                       const MatchOptions&);
  int rows_ = 0;
  std::vector<int16_t> widened_;
  std::vector<float> inv_norm_;
};

// The same rule as MatchExhaustive on the 8-bit descriptors (N x 128 CV_8U), with exact integer
// dot products scaled by the rows' inverse norms: the same correspondences as MatchExhaustive on
// the normalised rows except where two similarities differ by float rounding (about 1e-7), at
// less than half its cost (AVX-512 VNNI or AVX2 where the CPU has it, checked at run time; a plain loop
// otherwise).
std::vector<Correspondence> MatchExhaustiveU8(const cv::Mat& view_u8, const ExactFrame& frame,
                                              const MatchOptions& options);

// Exact dot products of `m` 8-bit rows (m x 128 bytes, contiguous) with `n` rows widened to 16
// bits (n x 128, contiguous): row r's with frame row j at out[r * n + j], by the kernel
// MatchExhaustiveU8 runs (the index's leaf scan uses it).
void DotsU8(const uint8_t* view_rows, int m, const int16_t* frame_rows, int n, int32_t* out);

// The integer kernels behind MatchExhaustiveU8, all exact: AVX-512 VNNI (four view rows at a
// time), AVX2, and a plain loop. The best one the CPU has is chosen at run time.
enum class U8Kernel { kBest, kVnni, kAvx2, kGeneric };
U8Kernel BestU8Kernel();
// For tests: run `kernel` from now on (kBest: the CPU's best again). False, and no change, when the
// CPU does not have it.
bool ForceU8KernelForTesting(U8Kernel kernel);

}  // namespace reacq
