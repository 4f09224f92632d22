// x % d for a divisor fixed over many calls, without a division: RANSAC draws four indices per
// hypothesis as Next() % n, and the 64-bit division was a visible part of a hypothesis's cost.
// The remainder is computed directly from a precomputed 128-bit reciprocal c = ceil(2^128 / d):
// x % d = floor(((c * x) mod 2^128) * d / 2^128), exact for every 64-bit x and 1 <= d < 2^64
// (Lemire, Kaser and Kurz, "Faster remainder by direct computation", 2019, Theorem 1 with
// F = 128 >= N + log2(d)). The same values as %, so the same samples.
#pragma once

#include <cstdint>

namespace reacq {

#if defined(__SIZEOF_INT128__)
__extension__ typedef unsigned __int128 Uint128;  // GCC and Clang on 64-bit targets

class ExactRemainder {
 public:
  explicit ExactRemainder(uint64_t d)
      : d_(d), c_(~static_cast<Uint128>(0) / d + 1) {}  // d = 1: c wraps to 0, x % 1 = 0
  uint64_t operator()(uint64_t x) const {
    const Uint128 low = c_ * x;  // mod 2^128
    // The top 64 bits of the 192-bit product low * d, from its two 64-bit halves.
    const Uint128 bottom = ((low & ~static_cast<uint64_t>(0)) * d_) >> 64;
    const Uint128 top = (low >> 64) * d_;
    return static_cast<uint64_t>((bottom + top) >> 64);
  }

 private:
  uint64_t d_;
  Uint128 c_;
};
#else
class ExactRemainder {  // no 128-bit integers: the division itself
 public:
  explicit ExactRemainder(uint64_t d) : d_(d) {}
  uint64_t operator()(uint64_t x) const { return x % d_; }

 private:
  uint64_t d_;
};
#endif

}  // namespace reacq
