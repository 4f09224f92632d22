#include "core/common/clock.h"

#include <chrono>
#include <cstdio>
#include <ctime>

namespace reacq {

int64_t WallClockNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string IsoTimeUtc(int64_t ns) {
  // Floor division, so that -1 ns is 1969-12-31T23:59:59.999Z.
  int64_t ms = ns / 1000000;
  if (ns % 1000000 < 0) --ms;
  int64_t s = ms / 1000;
  int64_t frac = ms % 1000;
  if (frac < 0) {
    frac += 1000;
    --s;
  }
  const std::time_t t = static_cast<std::time_t>(s);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char date[48];
  std::strftime(date, sizeof(date), "%Y-%m-%dT%H:%M:%S", &tm);
  char out[64];
  std::snprintf(out, sizeof(out), "%s.%03dZ", date, static_cast<int>(frac));
  return out;
}

}  // namespace reacq
