#include <algorithm>
#include <limits>

#include "tests/bench/bench_server.h"

namespace reacq::bench {

double FpsFromFinishTimes(const std::vector<std::vector<double>>& finish_ms, int warmup) {
  warmup = std::max(1, warmup);  // the interval starts at a finish time
  if (finish_ms.empty()) return 0.0;
  double t0 = -std::numeric_limits<double>::infinity();
  double t1 = std::numeric_limits<double>::infinity();
  for (const auto& times : finish_ms) {
    if (static_cast<int>(times.size()) <= warmup) return 0.0;
    t0 = std::max(t0, times[static_cast<size_t>(warmup - 1)]);
    t1 = std::min(t1, times.back());
  }
  if (!(t1 > t0)) return 0.0;
  int64_t frames = 0;
  for (const auto& times : finish_ms) {
    for (double t : times) {
      if (t > t0 && t <= t1) ++frames;
    }
  }
  return static_cast<double>(frames) / ((t1 - t0) / 1000.0);
}

}  // namespace reacq::bench
