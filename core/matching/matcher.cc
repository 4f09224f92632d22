#include "core/matching/matcher.h"

#include <algorithm>
#include <cmath>
#include <atomic>
#include <sstream>

#include <Eigen/Core>

#include "core/matching/simd.h"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define REACQ_HAVE_AVX2_KERNEL 1
#endif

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

namespace {

// The rule's decision for one view feature, given its best frame feature (-1: none) and the best
// and second-best similarities among `n` frame features: s1 >= s_min and, with the ratio test
// on, dist(best) <= ratio * dist(second best) in L2 of unit descriptors.
bool Keeps(int best, float s1, float s2, int n, const MatchOptions& options) {
  if (best < 0 || s1 < static_cast<float>(options.min_similarity)) return false;
  return PassesRatioTest(s1, s2, n > 1, options.max_distance_ratio);
}

}  // namespace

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
      if (!Keeps(best, s1, s2, n, options)) continue;
      out.push_back({start + r, best, s1});
    }
  }
  return out;
}

namespace {

constexpr int kDims = 128;  // SIFT

// Dot products of one widened view row with every widened frame row.
void DotsGeneric(const int16_t* v, const int16_t* frame, int n, int32_t* out) {
  for (int f = 0; f < n; ++f) {
    const int16_t* p = frame + static_cast<size_t>(f) * kDims;
    int32_t s = 0;
    for (int k = 0; k < kDims; ++k) s += static_cast<int32_t>(v[k]) * p[k];
    out[f] = s;
  }
}

#if defined(REACQ_HAVE_AVX2_KERNEL)
// The view row stays in eight registers; each frame row is eight 16-lane multiply-adds.
__attribute__((target("avx2"))) void DotsAvx2(const int16_t* v, const int16_t* frame, int n,
                                               int32_t* out) {
  __m256i a[8];
  for (int k = 0; k < 8; ++k) {
    a[k] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(v + 16 * k));
  }
  for (int f = 0; f < n; ++f) {
    const __m256i* p = reinterpret_cast<const __m256i*>(frame + static_cast<size_t>(f) * kDims);
    __m256i s0 = _mm256_madd_epi16(a[0], _mm256_loadu_si256(p));
    __m256i s1 = _mm256_madd_epi16(a[1], _mm256_loadu_si256(p + 1));
    s0 = _mm256_add_epi32(s0, _mm256_madd_epi16(a[2], _mm256_loadu_si256(p + 2)));
    s1 = _mm256_add_epi32(s1, _mm256_madd_epi16(a[3], _mm256_loadu_si256(p + 3)));
    s0 = _mm256_add_epi32(s0, _mm256_madd_epi16(a[4], _mm256_loadu_si256(p + 4)));
    s1 = _mm256_add_epi32(s1, _mm256_madd_epi16(a[5], _mm256_loadu_si256(p + 5)));
    s0 = _mm256_add_epi32(s0, _mm256_madd_epi16(a[6], _mm256_loadu_si256(p + 6)));
    s1 = _mm256_add_epi32(s1, _mm256_madd_epi16(a[7], _mm256_loadu_si256(p + 7)));
    s0 = _mm256_add_epi32(s0, s1);
    __m128i x = _mm_add_epi32(_mm256_castsi256_si128(s0), _mm256_extracti128_si256(s0, 1));
    x = _mm_add_epi32(x, _mm_shuffle_epi32(x, _MM_SHUFFLE(1, 0, 3, 2)));
    x = _mm_add_epi32(x, _mm_shuffle_epi32(x, _MM_SHUFFLE(2, 3, 0, 1)));
    out[f] = _mm_cvtsi128_si32(x);
  }
}

// GCC 12's 512-bit unpack intrinsics trip -Wmaybe-uninitialized on their own internals.
#pragma GCC diagnostic push
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// The same with AVX-512 VNNI (a fused 16-bit multiply-add into 32 bits): the four view rows stay
// in sixteen registers, a frame row is four loads and sixteen fused multiply-adds, and the four
// sums are reduced together by a transpose.
// Row q's dot with frame row f goes to out[4 * f + q] (`by_row` false) or out[q * n + f].
__attribute__((target("avx512f,avx512bw,avx512vnni"))) void Dots4Vnni(const int16_t* v,
                                                                        const int16_t* frame,
                                                                        int n, int32_t* out,
                                                                        bool by_row = false) {
  __m512i a[4][4];
  for (int r = 0; r < 4; ++r) {
    for (int k = 0; k < 4; ++k) a[r][k] = _mm512_loadu_si512(v + r * kDims + 32 * k);
  }
  for (int f = 0; f < n; ++f) {
    const int16_t* p = frame + static_cast<size_t>(f) * kDims;
    __m512i s[4] = {_mm512_setzero_si512(), _mm512_setzero_si512(), _mm512_setzero_si512(),
                    _mm512_setzero_si512()};
    for (int k = 0; k < 4; ++k) {
      const __m512i x = _mm512_loadu_si512(p + 32 * k);
      for (int r = 0; r < 4; ++r) s[r] = _mm512_dpwssd_epi32(s[r], x, a[r][k]);
    }
    // Interleave and add: each 128-bit lane ends up holding partial sums of rows 0..3.
    const __m512i s01 = _mm512_add_epi32(_mm512_unpacklo_epi32(s[0], s[1]),
                                         _mm512_unpackhi_epi32(s[0], s[1]));
    const __m512i s23 = _mm512_add_epi32(_mm512_unpacklo_epi32(s[2], s[3]),
                                         _mm512_unpackhi_epi32(s[2], s[3]));
    const __m512i q = _mm512_add_epi32(_mm512_unpacklo_epi64(s01, s23),
                                       _mm512_unpackhi_epi64(s01, s23));
    const __m256i h = _mm256_add_epi32(_mm512_castsi512_si256(q), _mm512_extracti64x4_epi64(q, 1));
    const __m128i sum = _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    if (!by_row) {
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + 4 * static_cast<size_t>(f)), sum);
    } else {
      out[f] = _mm_cvtsi128_si32(sum);
      out[n + f] = _mm_extract_epi32(sum, 1);
      out[2 * n + f] = _mm_extract_epi32(sum, 2);
      out[3 * n + f] = _mm_extract_epi32(sum, 3);
    }
  }
}

#pragma GCC diagnostic pop

bool CpuHasVnni() {
  static const bool has = __builtin_cpu_supports("avx512f") &&
                          __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512vnni");
  return has;
}

bool CpuHasAvx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}
#endif

std::atomic<int> forced_kernel{static_cast<int>(U8Kernel::kBest)};

// The kernel MatchExhaustiveU8 runs: the best this CPU has, or the one a test forced (when the
// CPU has it).
U8Kernel ChosenKernel() {
  const U8Kernel forced = static_cast<U8Kernel>(forced_kernel.load(std::memory_order_relaxed));
  if (forced != U8Kernel::kBest) return forced;
  return BestU8Kernel();
}

}  // namespace

U8Kernel BestU8Kernel() {
#if defined(REACQ_HAVE_AVX2_KERNEL)
  if (CpuHasVnni()) return U8Kernel::kVnni;
  if (CpuHasAvx2()) return U8Kernel::kAvx2;
#endif
  return U8Kernel::kGeneric;
}

bool ForceU8KernelForTesting(U8Kernel kernel) {
  bool has = true;
#if defined(REACQ_HAVE_AVX2_KERNEL)
  if (kernel == U8Kernel::kVnni) has = CpuHasVnni();
  if (kernel == U8Kernel::kAvx2) has = CpuHasAvx2();
#else
  if (kernel == U8Kernel::kVnni || kernel == U8Kernel::kAvx2) has = false;
#endif
  if (has) forced_kernel.store(static_cast<int>(kernel), std::memory_order_relaxed);
  return has;
}

void DotsU8(const uint8_t* view_rows, int m, const int16_t* frame_rows, int n, int32_t* out) {
  if (m <= 0 || n <= 0) return;
  const U8Kernel kernel = ChosenKernel();
  int16_t v[4 * kDims];
  int r = 0;
#if defined(REACQ_HAVE_AVX2_KERNEL)
  if (kernel == U8Kernel::kVnni) {
    for (; r + 4 <= m; r += 4) {
      const uint8_t* p = view_rows + static_cast<size_t>(r) * kDims;
      std::copy(p, p + 4 * kDims, v);
      Dots4Vnni(v, frame_rows, n, out + static_cast<size_t>(r) * n, /*by_row=*/true);
    }
  }
#endif
  for (; r < m; ++r) {
    const uint8_t* p = view_rows + static_cast<size_t>(r) * kDims;
    std::copy(p, p + kDims, v);
    int32_t* o = out + static_cast<size_t>(r) * n;
#if defined(REACQ_HAVE_AVX2_KERNEL)
    if (kernel != U8Kernel::kGeneric) {
      DotsAvx2(v, frame_rows, n, o);
    } else {
      DotsGeneric(v, frame_rows, n, o);
    }
#else
    DotsGeneric(v, frame_rows, n, o);
#endif
  }
}

float InverseNormU8(const uint8_t* p) {
  const int n2 = simd::DotU8(p, p, kDims);
  return n2 > 0 ? static_cast<float>(1.0 / std::sqrt(static_cast<double>(n2))) : 0.f;
}

ExactFrame::ExactFrame(const cv::Mat& frame_u8) : rows_(frame_u8.rows) {
  CV_Assert(frame_u8.rows == 0 || (frame_u8.type() == CV_8U && frame_u8.cols == kDims));
  widened_.resize(static_cast<size_t>(rows_) * kDims);
  inv_norm_.resize(static_cast<size_t>(rows_));
  for (int r = 0; r < rows_; ++r) {
    const uint8_t* p = frame_u8.ptr<uint8_t>(r);
    std::copy(p, p + kDims, widened_.begin() + static_cast<ptrdiff_t>(r) * kDims);
    inv_norm_[r] = InverseNormU8(p);
  }
}

std::vector<Correspondence> MatchExhaustiveU8(const cv::Mat& view_u8, const ExactFrame& frame,
                                              const MatchOptions& options) {
  std::vector<Correspondence> out;
  const int m = view_u8.rows;
  const int n = frame.rows_;
  if (m == 0 || n == 0) return out;
  CV_Assert(view_u8.type() == CV_8U && view_u8.cols == kDims);
  std::vector<int32_t> dots(static_cast<size_t>(n) * 4);
  int16_t v[4 * kDims];
  // View row `row`'s dot products with frame row j at dots[j * stride]: its best and second-best
  // similarities, and the correspondence if the rule keeps it (as MatchExhaustive: the first of
  // equal bests wins).
  auto keep = [&](int row, const int32_t* d, size_t stride, float vin) {
    int best = -1;
    float s1 = -2.f, s2 = -2.f;
    for (int j = 0; j < n; ++j) {
      const float sim = static_cast<float>(d[j * stride]) * vin * frame.inv_norm_[j];
      if (sim > s1) {
        s2 = s1;
        s1 = sim;
        best = j;
      } else if (sim > s2) {
        s2 = sim;
      }
    }
    if (Keeps(best, s1, s2, n, options)) out.push_back({row, best, s1});
  };
  const U8Kernel kernel = ChosenKernel();
  int r = 0;
#if defined(REACQ_HAVE_AVX2_KERNEL)
  // With VNNI, four view rows at a time (each frame row is read once for the four); the rest, and
  // every row on other CPUs, one by one.
  if (kernel == U8Kernel::kVnni) {
    for (; r + 4 <= m; r += 4) {
      float vin[4];
      for (int q = 0; q < 4; ++q) {
        const uint8_t* p = view_u8.ptr<uint8_t>(r + q);
        vin[q] = InverseNormU8(p);
        std::copy(p, p + kDims, v + q * kDims);
      }
      Dots4Vnni(v, frame.widened_.data(), n, dots.data());
      for (int q = 0; q < 4; ++q) keep(r + q, dots.data() + q, 4, vin[q]);
    }
  }
#endif
  for (; r < m; ++r) {
    const uint8_t* p = view_u8.ptr<uint8_t>(r);
    const float vin = InverseNormU8(p);
    std::copy(p, p + kDims, v);
#if defined(REACQ_HAVE_AVX2_KERNEL)
    if (kernel != U8Kernel::kGeneric) {
      DotsAvx2(v, frame.widened_.data(), n, dots.data());
    } else {
      DotsGeneric(v, frame.widened_.data(), n, dots.data());
    }
#else
    DotsGeneric(v, frame.widened_.data(), n, dots.data());
#endif
    keep(r, dots.data(), 1, vin);
  }
  return out;
}

}  // namespace reacq
