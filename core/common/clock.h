// Wall-clock time as every program stamps and prints it: nanoseconds since the Unix epoch (the
// proto's timestamp_ns) and its ISO-8601 UTC text.
#pragma once

#include <cstdint>
#include <string>

namespace reacq {

// Now, in ns since the Unix epoch (std::chrono::system_clock).
int64_t WallClockNs();

// "2026-12-21T19:57:12.345Z" (UTC, milliseconds). Times before the epoch are printed too
// (floored to the millisecond).
std::string IsoTimeUtc(int64_t ns);

}  // namespace reacq
