// core/geometry/polygon: area, simplicity, convexity, point-in-polygon, hull, intersection, IoU,
// and the validation of user gestures.
#include "core/geometry/polygon.h"

#include <cmath>
#include <limits>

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

const Polygon kSquare = {{0, 0}, {10, 0}, {10, 10}, {0, 10}};  // clockwise on screen (y down)

TEST(PolygonTest, AreaOfSquareTriangleAndLShape) {
  EXPECT_DOUBLE_EQ(Area(kSquare), 100.0);
  EXPECT_DOUBLE_EQ(Area({{0, 0}, {4, 0}, {0, 3}}), 6.0);
  const Polygon l = {{0, 0}, {4, 0}, {4, 1}, {1, 1}, {1, 3}, {0, 3}};
  EXPECT_DOUBLE_EQ(Area(l), 6.0);
  EXPECT_DOUBLE_EQ(Area({}), 0.0);
  EXPECT_DOUBLE_EQ(Area({{1, 1}, {2, 2}}), 0.0);
}

TEST(PolygonTest, SignedAreaFlipsWithOrientation) {
  // Header convention: positive when counter-clockwise in a y-up frame.
  EXPECT_DOUBLE_EQ(SignedArea(kSquare), 100.0);
  const Polygon reversed(kSquare.rbegin(), kSquare.rend());
  EXPECT_DOUBLE_EQ(SignedArea(reversed), -100.0);
}

TEST(PolygonTest, SimplicityDetectsCrossingEdges) {
  EXPECT_TRUE(IsSimple(kSquare));
  EXPECT_TRUE(IsSimple({{0, 0}, {4, 0}, {4, 1}, {1, 1}, {1, 3}, {0, 3}}));  // concave but simple
  const Polygon bowtie = {{0, 0}, {10, 10}, {10, 0}, {0, 10}};
  EXPECT_FALSE(IsSimple(bowtie));
  // A vertex touching a non-adjacent edge counts as intersecting.
  EXPECT_FALSE(IsSimple({{0, 0}, {10, 0}, {5, 0}, {5, 5}}));
  // Repeated vertex (zero-length edge).
  EXPECT_FALSE(IsSimple({{0, 0}, {10, 0}, {10, 0}, {0, 10}}));
}

TEST(PolygonTest, Convexity) {
  EXPECT_TRUE(IsConvex(kSquare));
  EXPECT_TRUE(IsConvex(Polygon(kSquare.rbegin(), kSquare.rend())));
  EXPECT_FALSE(IsConvex({{0, 0}, {4, 0}, {4, 1}, {1, 1}, {1, 3}, {0, 3}}));
  EXPECT_FALSE(IsConvex({{0, 0}, {10, 10}, {10, 0}, {0, 10}}));  // bowtie
  EXPECT_FALSE(IsConvex({{0, 0}, {1, 1}}));
}

TEST(PolygonTest, PointInPolygon) {
  EXPECT_TRUE(PointInPolygon(kSquare, {5, 5}));
  EXPECT_TRUE(PointInPolygon(kSquare, {0.01, 9.99}));
  EXPECT_FALSE(PointInPolygon(kSquare, {10.01, 5}));
  EXPECT_FALSE(PointInPolygon(kSquare, {-5, -5}));
  const Polygon l = {{0, 0}, {4, 0}, {4, 1}, {1, 1}, {1, 3}, {0, 3}};
  EXPECT_TRUE(PointInPolygon(l, {0.5, 2.5}));
  EXPECT_TRUE(PointInPolygon(l, {3.5, 0.5}));
  EXPECT_FALSE(PointInPolygon(l, {3, 2}));  // in the notch
}

TEST(PolygonTest, BoundingBoxAndCentroid) {
  const Polygon tri = {{1, 2}, {7, 2}, {1, 8}};
  const cv::Rect2d box = BoundingBox(tri);
  EXPECT_DOUBLE_EQ(box.x, 1);
  EXPECT_DOUBLE_EQ(box.y, 2);
  EXPECT_DOUBLE_EQ(box.width, 6);
  EXPECT_DOUBLE_EQ(box.height, 6);
  const cv::Point2d c = Centroid(tri);
  EXPECT_NEAR(c.x, 3, 1e-12);
  EXPECT_NEAR(c.y, 4, 1e-12);
  // The area centroid, not the vertex mean: extra collinear vertices do not move it.
  const Polygon square_with_extra = {{0, 0}, {2, 0}, {4, 0}, {6, 0}, {10, 0}, {10, 10}, {0, 10}};
  EXPECT_NEAR(Centroid(square_with_extra).x, 5, 1e-12);
  EXPECT_NEAR(Centroid(square_with_extra).y, 5, 1e-12);
}

TEST(PolygonTest, ConvexHullDropsInteriorPoints) {
  const Polygon pts = {{0, 0}, {10, 0}, {5, 5}, {10, 10}, {0, 10}, {3, 4}};
  const Polygon hull = ConvexHull(pts);
  EXPECT_EQ(hull.size(), 4u);
  EXPECT_DOUBLE_EQ(Area(hull), 100.0);
  EXPECT_TRUE(IsConvex(hull));
}

TEST(PolygonTest, ScaledAboutCentroid) {
  const Polygon square = {{10, 10}, {30, 10}, {30, 30}, {10, 30}};
  const Polygon grown = ScaledAboutCentroid(square, 1.5);
  ASSERT_EQ(grown.size(), 4u);
  EXPECT_NEAR(grown[0].x, 5, 1e-12);
  EXPECT_NEAR(grown[0].y, 5, 1e-12);
  EXPECT_NEAR(grown[2].x, 35, 1e-12);
  EXPECT_NEAR(Area(grown), 2.25 * Area(square), 1e-9);
  EXPECT_NEAR(Centroid(grown).x, 20, 1e-12);
  const Polygon same = ScaledAboutCentroid(square, 1.0);
  ASSERT_EQ(same.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_NEAR(cv::norm(same[i] - square[i]), 0.0, 1e-12);
}

TEST(PolygonTest, ConvexIntersectionArea) {
  const Polygon shifted = {{5, 5}, {15, 5}, {15, 15}, {5, 15}};
  EXPECT_NEAR(ConvexIntersectionArea(kSquare, shifted), 25.0, 1e-6);
  EXPECT_NEAR(ConvexIntersectionArea(kSquare, kSquare), 100.0, 1e-6);
  const Polygon far = {{50, 50}, {60, 50}, {60, 60}};
  EXPECT_NEAR(ConvexIntersectionArea(kSquare, far), 0.0, 1e-9);
  // A diamond inscribed in the square: half the square.
  const Polygon diamond = {{5, 0}, {10, 5}, {5, 10}, {0, 5}};
  EXPECT_NEAR(ConvexIntersectionArea(kSquare, diamond), 50.0, 1e-6);
}

TEST(PolygonTest, HullIoUAndBoxIoU) {
  const Polygon shifted = {{5, 5}, {15, 5}, {15, 15}, {5, 15}};
  EXPECT_NEAR(HullIoU(kSquare, shifted), 25.0 / 175.0, 1e-6);
  EXPECT_NEAR(HullIoU(kSquare, kSquare), 1.0, 1e-9);
  EXPECT_NEAR(HullIoU(kSquare, {{20, 20}, {30, 20}, {30, 30}}), 0.0, 1e-12);
  EXPECT_NEAR(BoxIoU({0, 0, 10, 10}, {5, 5, 10, 10}), 25.0 / 175.0, 1e-12);
  EXPECT_NEAR(BoxIoU({0, 0, 10, 10}, {20, 0, 10, 10}), 0.0, 1e-12);
}

TEST(PolygonTest, RectPolygon) {
  const Polygon p = RectPolygon({2, 3, 4, 5});
  ASSERT_EQ(p.size(), 4u);
  EXPECT_DOUBLE_EQ(Area(p), 20.0);
  EXPECT_EQ(BoundingBox(p), cv::Rect2d(2, 3, 4, 5));
}

// ---- ValidateGesture: each bad input gets INVALID_ARGUMENT and a message that says why.

TEST(ValidateGestureTest, AcceptsAGoodLasso) {
  EXPECT_OK(ValidateGesture({{100, 100}, {300, 120}, {320, 300}, {90, 280}}, 640, 480));
}

TEST(ValidateGestureTest, FewerThanThreePoints) {
  EXPECT_THAT(ValidateGesture({{10, 10}, {50, 50}}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("2"), HasSubstr("3"))));
  EXPECT_THAT(ValidateGesture({}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("0"), HasSubstr("3"))));
}

TEST(ValidateGestureTest, NonFiniteCoordinate) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(ValidateGesture({{10, 10}, {50, nan}, {10, 50}}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("finite")));
}

TEST(ValidateGestureTest, SelfIntersecting) {
  EXPECT_THAT(ValidateGesture({{100, 100}, {200, 200}, {200, 100}, {100, 200}}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("self-intersect")));
}

TEST(ValidateGestureTest, ZeroArea) {
  // Collinear points: no two non-adjacent edges cross, but the polygon encloses nothing.
  const Status s = ValidateGesture({{100, 100}, {200, 100}, {300, 100}}, 640, 480);
  EXPECT_THAT(s, StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("area")));
}

TEST(ValidateGestureTest, OutsideTheImage) {
  EXPECT_THAT(ValidateGesture({{600, 400}, {700, 400}, {700, 470}}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument,
                       AllOf(HasSubstrNoCase("outside"), HasSubstr("640"))));
  EXPECT_THAT(ValidateGesture({{-20, 10}, {50, 10}, {50, 60}}, 640, 480),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("outside")));
}

TEST(ValidateGestureTest, HalfPixelBorderIsAllowed) {
  EXPECT_OK(ValidateGesture({{-0.5, -0.5}, {639.5, -0.5}, {639.5, 479.5}, {-0.5, 479.5}}, 640, 480));
  EXPECT_FALSE(ValidateGesture({{-0.6, 0}, {639, 0}, {639, 479}}, 640, 480).ok());
}

}  // namespace
}  // namespace reacq
