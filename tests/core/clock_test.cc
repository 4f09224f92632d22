#include "core/common/clock.h"

#include <gtest/gtest.h>

#include "core/common/rpc_codes.h"

namespace reacq {
namespace {

TEST(ClockTest, IsoTimeUtcPrintsMillisecondsInUtc) {
  EXPECT_EQ(IsoTimeUtc(0), "1970-01-01T00:00:00.000Z");
  // 2026-12-21T19:57:12.345678901Z: milliseconds truncated, not rounded.
  EXPECT_EQ(IsoTimeUtc(1797883032345678901LL), "2026-12-21T19:57:12.345Z");
  EXPECT_EQ(IsoTimeUtc(-1), "1969-12-31T23:59:59.999Z");
  EXPECT_EQ(IsoTimeUtc(-1000000000LL), "1969-12-31T23:59:59.000Z");
}

TEST(ClockTest, WallClockNsIsTodaysTime) {
  const int64_t now = WallClockNs();
  EXPECT_GT(now, 1700000000LL * 1000000000LL);  // after 2023-11
  EXPECT_LE(now, WallClockNs());
}

TEST(RpcCodesTest, CanonicalNamesByNumber) {
  EXPECT_EQ(RpcCodeName(0), "OK");
  EXPECT_EQ(RpcCodeName(3), "INVALID_ARGUMENT");
  EXPECT_EQ(RpcCodeName(5), "NOT_FOUND");
  EXPECT_EQ(RpcCodeName(8), "RESOURCE_EXHAUSTED");
  EXPECT_EQ(RpcCodeName(13), "INTERNAL");
  EXPECT_EQ(RpcCodeName(16), "UNAUTHENTICATED");
  EXPECT_EQ(RpcCodeName(17), "CODE_17");
  EXPECT_EQ(RpcCodeName(-1), "CODE_-1");
}

}  // namespace
}  // namespace reacq
