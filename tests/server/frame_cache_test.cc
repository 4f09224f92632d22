#include "server/frame_cache.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace reacq::server {
namespace {

using ::testing::HasSubstr;

std::shared_ptr<const Frame> MakeFrame(const std::string& camera, int64_t timestamp_ns,
                                       int side = 10) {
  auto f = std::make_shared<Frame>();
  f->camera_id = camera;
  f->timestamp_ns = timestamp_ns;
  f->image = cv::Mat(side, side, CV_8UC3, cv::Scalar::all(static_cast<double>(timestamp_ns % 256)));
  return f;
}

TEST(FrameCache, FindsByFrameIdSequenceTimestampAndLatest) {
  FrameCache cache(4, 1 << 20);
  cache.Put(10, 1, MakeFrame("a", 100));
  cache.Put(11, 2, MakeFrame("a", 200));
  cache.Put(12, 1, MakeFrame("b", 300));
  auto latest = cache.Find("a", {});
  ASSERT_TRUE(latest.ok());
  EXPECT_EQ((*latest)->timestamp_ns, 200);
  auto by_id = cache.Find("a", {FrameSelector::Kind::kFrameId, 10});
  ASSERT_TRUE(by_id.ok());
  EXPECT_EQ((*by_id)->timestamp_ns, 100);
  auto by_sequence = cache.Find("b", {FrameSelector::Kind::kSequence, 1});
  ASSERT_TRUE(by_sequence.ok());
  EXPECT_EQ((*by_sequence)->timestamp_ns, 300);
  auto by_time = cache.Find("a", {FrameSelector::Kind::kTimestamp, 200});
  ASSERT_TRUE(by_time.ok());
  EXPECT_EQ((*by_time)->camera_id, "a");
}

TEST(FrameCache, UnknownReferencesAreNotFoundSayingWhatIsHeld) {
  FrameCache cache(4, 1 << 20);
  cache.Put(10, 1, MakeFrame("a", 100));
  cache.Put(11, 2, MakeFrame("a", 200));
  auto missing = cache.Find("a", {FrameSelector::Kind::kFrameId, 99});
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("frame_id 99"));
  EXPECT_THAT(missing.status().message(), HasSubstr("frame_id 10 to 11"));
  auto no_camera = cache.Find("zzz", {});
  EXPECT_EQ(no_camera.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(no_camera.status().message(), HasSubstr("camera 'zzz'"));
}

TEST(FrameCache, KeepsTheNewestPerCameraAndWithinTheByteBudget) {
  FrameCache cache(3, 1 << 20);
  for (int i = 1; i <= 5; ++i) cache.Put(static_cast<uint64_t>(i), 0, MakeFrame("a", i));
  EXPECT_EQ(cache.size(), 3);
  EXPECT_FALSE(cache.Find("a", {FrameSelector::Kind::kFrameId, 2}).ok());
  EXPECT_TRUE(cache.Find("a", {FrameSelector::Kind::kFrameId, 3}).ok());

  // 100x100x3 = 30000 bytes per frame; a budget of 70000 holds two, the oldest go first
  // whatever their camera.
  FrameCache small(10, 70000);
  small.Put(1, 0, MakeFrame("a", 1, 100));
  small.Put(2, 0, MakeFrame("b", 2, 100));
  small.Put(3, 0, MakeFrame("a", 3, 100));
  EXPECT_EQ(small.size(), 2);
  EXPECT_LE(small.bytes(), 70000);
  EXPECT_FALSE(small.Find("a", {FrameSelector::Kind::kFrameId, 1}).ok());
  EXPECT_TRUE(small.Find("b", {FrameSelector::Kind::kFrameId, 2}).ok());
  EXPECT_TRUE(small.Find("a", {FrameSelector::Kind::kFrameId, 3}).ok());
}

TEST(FrameCache, ZeroCapacityDisablesIt) {
  FrameCache cache(0, 1 << 20);
  cache.Put(1, 0, MakeFrame("a", 1));
  EXPECT_EQ(cache.size(), 0);
  EXPECT_EQ(cache.Find("a", {}).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace reacq::server
