// Dot products of SIFT descriptors, the inner loop of matching and of the index's tree descent.
// SSE2 is part of every x86-64 CPU, so the intrinsics need no runtime dispatch; elsewhere the
// plain loops are used (compilers vectorise the integer one; the float one keeps eight partial
// sums so that it is not bound by the latency of a single accumulator).
#pragma once

#include <cstdint>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace reacq {
namespace simd {

// Sum of a[k] * b[k] over n bytes (128 for SIFT; 16 at a time, the rest one by one).
inline int DotU8(const uint8_t* a, const uint8_t* b, int n) {
#if defined(__SSE2__)
  const __m128i zero = _mm_setzero_si128();
  __m128i acc = _mm_setzero_si128();
  int k = 0;
  for (; k + 16 <= n; k += 16) {
    const __m128i va = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a + k));
    const __m128i vb = _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + k));
    // Widen to 16 bits; madd multiplies and adds pairs into 32 bits (255 * 255 * 2 fits).
    acc = _mm_add_epi32(acc, _mm_madd_epi16(_mm_unpacklo_epi8(va, zero),
                                            _mm_unpacklo_epi8(vb, zero)));
    acc = _mm_add_epi32(acc, _mm_madd_epi16(_mm_unpackhi_epi8(va, zero),
                                            _mm_unpackhi_epi8(vb, zero)));
  }
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(1, 0, 3, 2)));
  acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(2, 3, 0, 1)));
  int s = _mm_cvtsi128_si32(acc);
  for (; k < n; ++k) s += static_cast<int>(a[k]) * static_cast<int>(b[k]);
  return s;
#else
  int s = 0;
  for (int k = 0; k < n; ++k) s += static_cast<int>(a[k]) * static_cast<int>(b[k]);
  return s;
#endif
}

// Sum of a[k] * b[k] over n floats; n a multiple of 8.
inline float DotF32(const float* a, const float* b, int n) {
#if defined(__SSE2__)
  __m128 s0 = _mm_setzero_ps();
  __m128 s1 = _mm_setzero_ps();
  for (int k = 0; k < n; k += 8) {
    s0 = _mm_add_ps(s0, _mm_mul_ps(_mm_loadu_ps(a + k), _mm_loadu_ps(b + k)));
    s1 = _mm_add_ps(s1, _mm_mul_ps(_mm_loadu_ps(a + k + 4), _mm_loadu_ps(b + k + 4)));
  }
  s0 = _mm_add_ps(s0, s1);
  s0 = _mm_add_ps(s0, _mm_movehl_ps(s0, s0));
  s0 = _mm_add_ss(s0, _mm_shuffle_ps(s0, s0, 1));
  return _mm_cvtss_f32(s0);
#else
  float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  for (int k = 0; k < n; k += 8) {
    for (int j = 0; j < 8; ++j) s[j] += a[k + j] * b[k + j];
  }
  return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
#endif
}

#if defined(__x86_64__)
// DotF32 with AVX, bit for bit: lane j < 4 of the one 8-lane accumulator is lane j of DotF32's
// first 4-lane accumulator, lane 4 + j of its second, each added to in the same order; the
// reduction adds the halves and then does what DotF32 does. No FMA (the target is "avx" only),
// so every product and sum is rounded as there. The caller checks the CPU (CpuHasAvx).
__attribute__((target("avx"))) inline float DotF32Avx(const float* a, const float* b, int n) {
  __m256 s = _mm256_setzero_ps();
  for (int k = 0; k < n; k += 8) {
    s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_loadu_ps(a + k), _mm256_loadu_ps(b + k)));
  }
  __m128 s0 = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps(s, 1));
  s0 = _mm_add_ps(s0, _mm_movehl_ps(s0, s0));
  s0 = _mm_add_ss(s0, _mm_shuffle_ps(s0, s0, 1));
  return _mm_cvtss_f32(s0);
}

inline bool CpuHasAvx() {
  static const bool has = __builtin_cpu_supports("avx");
  return has;
}
#endif

}  // namespace simd
}  // namespace reacq
