// core/model: Object / View / Pose6D, and the versioned byte serialisation (round trip of every
// field, bit-exact; version and magic checks; truncated and corrupt input never crash).
#include "core/model/model.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testlib/status_matchers.h"

namespace reacq {
namespace {

using ::reacq::testing::HasSubstrNoCase;
using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::AnyOf;
using ::testing::HasSubstr;

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

View MakeView(int64_t id, int n, bool with_pose, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1000, 1000);
  View v;
  v.id = id;
  v.timestamp_ns = 1700000000123456789LL + id;
  v.camera_id = "front-left \xC3\xA9";  // non-ASCII survives
  v.from_user = id == 1;
  v.gesture = {{u(rng), u(rng)}, {u(rng), u(rng)}, {u(rng), u(rng)}, {0.1, 1.0 / 3.0}};
  v.teach_gesture_undistorted = {{u(rng), u(rng)}, {u(rng), u(rng)}, {u(rng), u(rng)}};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) v.teach_from_view(r, c) = u(rng) / 997.0;
  }
  if (with_pose) v.robot_pose = Pose6D{1.5, -2.25, 0.125, 0.01, -0.02, 3.0};
  v.image_width = 1296;
  v.image_height = 964;
  for (int i = 0; i < n; ++i) {
    v.points.emplace_back(u(rng), u(rng));
    v.points_undistorted.emplace_back(u(rng), u(rng));
  }
  v.descriptors = cv::Mat(n, 128, CV_8U);
  if (n > 0) {
    cv::RNG cvrng(seed);
    cvrng.fill(v.descriptors, cv::RNG::UNIFORM, 0, 256);
  }
  v.scale_to_teach = 1.0 / 7.0 + static_cast<double>(id);
  return v;
}

Object MakeObject() {
  Object o;
  o.id = 42;
  o.name = "tire pallet";
  o.created_ns = 1700000000000000000LL;
  o.views.push_back(MakeView(1, 37, true, 1));
  o.views.push_back(MakeView(3, 0, false, 2));  // a view with no keypoints still round-trips
  o.views.push_back(MakeView(4, 200, true, 3));
  o.next_view_id = 5;
  LastSeen s;
  s.timestamp_ns = 1700000000999LL;
  s.camera_id = "mast";
  s.polygon = {{1, 2}, {3, 4}, {5, 0.7}};
  s.confidence = 0.4321;
  s.view_id = 3;
  s.robot_pose = Pose6D{10, 20, 30, 0.1, 0.2, 0.3};
  o.last_seen = s;
  o.world = WorldEstimate{1.25, 2.5, 0.0, -1.0};
  return o;
}

void ExpectSamePolygon(const Polygon& a, const Polygon& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(SameBits(a[i].x, b[i].x) && SameBits(a[i].y, b[i].y)) << i;
  }
}

void ExpectSamePose(const std::optional<Pose6D>& a, const std::optional<Pose6D>& b) {
  ASSERT_EQ(a.has_value(), b.has_value());
  if (!a) return;
  EXPECT_TRUE(SameBits(a->x_m, b->x_m));
  EXPECT_TRUE(SameBits(a->y_m, b->y_m));
  EXPECT_TRUE(SameBits(a->z_m, b->z_m));
  EXPECT_TRUE(SameBits(a->roll_rad, b->roll_rad));
  EXPECT_TRUE(SameBits(a->pitch_rad, b->pitch_rad));
  EXPECT_TRUE(SameBits(a->yaw_rad, b->yaw_rad));
}

void ExpectSameView(const View& a, const View& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.timestamp_ns, b.timestamp_ns);
  EXPECT_EQ(a.camera_id, b.camera_id);
  EXPECT_EQ(a.from_user, b.from_user);
  ExpectSamePolygon(a.gesture, b.gesture);
  ExpectSamePolygon(a.teach_gesture_undistorted, b.teach_gesture_undistorted);
  EXPECT_EQ(std::memcmp(a.teach_from_view.val, b.teach_from_view.val, sizeof(a.teach_from_view.val)), 0);
  ExpectSamePose(a.robot_pose, b.robot_pose);
  EXPECT_EQ(a.image_width, b.image_width);
  EXPECT_EQ(a.image_height, b.image_height);
  EXPECT_TRUE(SameBits(a.scale_to_teach, b.scale_to_teach));
  ExpectSamePolygon(a.points, b.points);
  ExpectSamePolygon(a.points_undistorted, b.points_undistorted);
  ASSERT_EQ(a.descriptors.rows, b.descriptors.rows);
  if (a.descriptors.rows > 0) {
    EXPECT_EQ(b.descriptors.type(), CV_8U);
    EXPECT_EQ(b.descriptors.cols, 128);
    EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 0.0);
  }
}

void ExpectSameObject(const Object& a, const Object& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.created_ns, b.created_ns);
  EXPECT_EQ(a.next_view_id, b.next_view_id);
  ASSERT_EQ(a.views.size(), b.views.size());
  for (size_t i = 0; i < a.views.size(); ++i) {
    SCOPED_TRACE("view " + std::to_string(i));
    ExpectSameView(a.views[i], b.views[i]);
  }
  ASSERT_EQ(a.last_seen.has_value(), b.last_seen.has_value());
  if (a.last_seen) {
    EXPECT_EQ(a.last_seen->timestamp_ns, b.last_seen->timestamp_ns);
    EXPECT_EQ(a.last_seen->camera_id, b.last_seen->camera_id);
    ExpectSamePolygon(a.last_seen->polygon, b.last_seen->polygon);
    EXPECT_TRUE(SameBits(a.last_seen->confidence, b.last_seen->confidence));
    EXPECT_EQ(a.last_seen->view_id, b.last_seen->view_id);
    ExpectSamePose(a.last_seen->robot_pose, b.last_seen->robot_pose);
  }
  ASSERT_EQ(a.world.has_value(), b.world.has_value());
  if (a.world) {
    EXPECT_TRUE(SameBits(a.world->x_m, b.world->x_m));
    EXPECT_TRUE(SameBits(a.world->y_m, b.world->y_m));
    EXPECT_TRUE(SameBits(a.world->z_m, b.world->z_m));
    EXPECT_TRUE(SameBits(a.world->heading_rad, b.world->heading_rad));
  }
}

TEST(SerializeObjectTest, RoundTripKeepsEveryFieldBitExact) {
  const Object o = MakeObject();
  const std::string bytes = SerializeObject(o);
  StatusOr<Object> back = DeserializeObject(bytes);
  ASSERT_OK(back);
  ExpectSameObject(o, *back);
  // Serialising again gives the same bytes (a stable format).
  EXPECT_EQ(SerializeObject(*back), bytes);
}

TEST(SerializeObjectTest, MinimalObjectRoundTrips) {
  Object o;
  o.id = 1;
  o.name = "";
  const StatusOr<Object> back = DeserializeObject(SerializeObject(o));
  ASSERT_OK(back);
  ExpectSameObject(o, *back);
  EXPECT_FALSE(back->last_seen.has_value());
  EXPECT_FALSE(back->world.has_value());
}

TEST(SerializeObjectTest, SpecialDoublesSurvive) {
  Object o = MakeObject();
  o.views[0].gesture[0] = {-0.0, std::numeric_limits<double>::denorm_min()};
  o.views[0].scale_to_teach = std::numeric_limits<double>::max();
  const StatusOr<Object> back = DeserializeObject(SerializeObject(o));
  ASSERT_OK(back);
  ExpectSameObject(o, *back);
}

TEST(SerializeObjectTest, FormatStartsWithMagicAndVersion) {
  const std::string bytes = SerializeObject(MakeObject());
  ASSERT_GE(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(0, 4), "RQOB");
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 4, 4);  // little-endian host assumed (x86/ARM)
  EXPECT_EQ(version, kObjectFormatVersion);
}

TEST(SerializeObjectTest, UnknownVersionIsFailedPrecondition) {
  std::string bytes = SerializeObject(MakeObject());
  const uint32_t future = kObjectFormatVersion + 1;
  std::memcpy(&bytes[4], &future, 4);
  EXPECT_THAT(DeserializeObject(bytes),
              StatusIs(StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr("version"), HasSubstr(std::to_string(future)))));
}

TEST(SerializeObjectTest, BadMagicIsDataLoss) {
  std::string bytes = SerializeObject(MakeObject());
  bytes[0] = 'X';
  EXPECT_THAT(DeserializeObject(bytes), StatusIs(StatusCode::kDataLoss, HasSubstrNoCase("magic")));
  EXPECT_THAT(DeserializeObject("not an object at all"), StatusIs(StatusCode::kDataLoss, HasSubstrNoCase("magic")));
  // A view is not an object.
  EXPECT_THAT(DeserializeObject(SerializeView(MakeView(1, 3, false, 1))),
              StatusIs(StatusCode::kDataLoss, HasSubstrNoCase("magic")));
}

TEST(SerializeObjectTest, EveryTruncationIsDataLossNeverACrash) {
  const std::string bytes = SerializeObject(MakeObject());
  for (size_t len = 0; len < bytes.size(); ++len) {
    const StatusOr<Object> r = DeserializeObject(bytes.substr(0, len));
    ASSERT_FALSE(r.ok()) << "prefix of " << len << " of " << bytes.size() << " bytes accepted";
    ASSERT_EQ(r.status().code(), StatusCode::kDataLoss) << len << ": " << r.status().ToString();
  }
}

TEST(SerializeObjectTest, TrailingBytesAreDataLoss) {
  const std::string bytes = SerializeObject(MakeObject()) + "x";
  EXPECT_THAT(DeserializeObject(bytes), StatusIs(StatusCode::kDataLoss, HasSubstrNoCase("trailing")));
}

TEST(SerializeObjectTest, CorruptBytesNeverCrash) {
  // Random byte flips anywhere: either a clean error or an object (flips in payload doubles
  // are undetectable); never a crash, an exception or a huge allocation.
  const std::string bytes = SerializeObject(MakeObject());
  std::mt19937_64 rng(7);
  int errors = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string c = bytes;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) c[rng() % c.size()] = static_cast<char>(rng());
    const StatusOr<Object> r = DeserializeObject(c);
    if (!r.ok()) {
      ++errors;
      EXPECT_THAT(r.status().code(), AnyOf(StatusCode::kDataLoss, StatusCode::kFailedPrecondition))
          << r.status().ToString();
    }
  }
  EXPECT_GT(errors, 0);
}

TEST(SerializeObjectTest, HugeCountsAreRejectedNotAllocated) {
  // Overwrite the view count (after the fixed header) with 0xFFFFFFFF.
  Object o;
  o.id = 1;
  o.name = "a";
  std::string bytes = SerializeObject(o);
  ASSERT_GE(bytes.size(), 4u);
  const uint32_t huge = 0xFFFFFFFFu;
  std::memcpy(&bytes[bytes.size() - 4], &huge, 4);
  EXPECT_THAT(DeserializeObject(bytes), StatusIs(StatusCode::kDataLoss, ::testing::_));
}

TEST(SerializeViewTest, RoundTrip) {
  const View v = MakeView(7, 64, true, 9);
  StatusOr<View> back = DeserializeView(SerializeView(v));
  ASSERT_OK(back);
  ExpectSameView(v, *back);
}

TEST(SerializeViewTest, EveryTruncationIsDataLoss) {
  const std::string bytes = SerializeView(MakeView(7, 5, true, 9));
  for (size_t len = 0; len < bytes.size(); ++len) {
    const StatusOr<View> r = DeserializeView(bytes.substr(0, len));
    ASSERT_FALSE(r.ok()) << len;
    ASSERT_EQ(r.status().code(), StatusCode::kDataLoss) << len << ": " << r.status().ToString();
  }
}

TEST(SerializeViewTest, UnknownVersionIsFailedPrecondition) {
  std::string bytes = SerializeView(MakeView(7, 5, true, 9));
  const uint32_t old = 0;
  std::memcpy(&bytes[4], &old, 4);
  EXPECT_THAT(DeserializeView(bytes), StatusIs(StatusCode::kFailedPrecondition, HasSubstr("version")));
}

TEST(Pose6DTest, CheckRejectsNaNAndInfinityNamingTheField) {
  EXPECT_OK(Pose6D{}.Check());
  Pose6D p;
  p.yaw_rad = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(p.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("yaw"), HasSubstrNoCase("nan"))));
  p = Pose6D();
  p.y_m = std::numeric_limits<double>::infinity();
  EXPECT_THAT(p.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("y"), HasSubstrNoCase("inf"))));
}

TEST(Pose6DTest, DistanceIsEuclideanInPosition) {
  const Pose6D a{0, 0, 0, 0, 0, 0};
  const Pose6D b{3, 4, 12, 1, 2, 3};  // orientation does not count
  EXPECT_DOUBLE_EQ(DistanceM(a, b), 13.0);
  EXPECT_DOUBLE_EQ(DistanceM(b, a), 13.0);
  EXPECT_DOUBLE_EQ(DistanceM(b, b), 0.0);
}

}  // namespace
}  // namespace reacq
