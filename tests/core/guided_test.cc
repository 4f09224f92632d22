// Guided matching (core/matching/guided): each view feature is matched only against the frame
// features within the radius of its predicted position, best similarity first, with the bar and
// the distinctiveness test among those candidates.
#include "core/matching/guided.h"

#include <gtest/gtest.h>

#include <random>

namespace reacq {
namespace {

cv::Mat RandomDescriptors(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(0, 255);
  cv::Mat m(n, 128, CV_8U);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < 128; ++j) m.at<uchar>(i, j) = static_cast<uchar>(d(rng));
  }
  return m;
}

TEST(FrameGridTest, NearReturnsExactlyThePointsInTheSquare) {
  std::vector<cv::Point2d> pts;
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 20; ++x) pts.emplace_back(x * 10.0, y * 10.0);
  }
  const FrameGrid grid(pts, RandomDescriptors(static_cast<int>(pts.size()), 1), 12.0);
  std::vector<int> near;
  grid.Near({50, 50}, 10.5, &near);
  EXPECT_EQ(near.size(), 9u);  // (40..60) x (40..60)
  for (int i : near) {
    EXPECT_LE(std::abs(pts[i].x - 50), 10.5);
    EXPECT_LE(std::abs(pts[i].y - 50), 10.5);
  }
  grid.Near({-100, -100}, 5, &near);
  EXPECT_TRUE(near.empty());
  grid.Near({std::nan(""), 0}, 5, &near);
  EXPECT_TRUE(near.empty());
}

TEST(MatchGuidedTest, FindsTheSameDescriptorNearItsPredictionOnly) {
  // Frame: 200 random features; the view holds copies of 20 of them, predicted 3 px off.
  const cv::Mat frame_desc = RandomDescriptors(200, 2);
  std::vector<cv::Point2d> frame_pts;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 600);
  for (int i = 0; i < 200; ++i) frame_pts.emplace_back(u(rng), u(rng));
  const FrameGrid grid(frame_pts, frame_desc, 12.0);
  cv::Mat view_desc(20, 128, CV_8U);
  std::vector<cv::Point2d> predicted;
  for (int i = 0; i < 20; ++i) {
    frame_desc.row(i * 10).copyTo(view_desc.row(i));
    predicted.push_back(frame_pts[i * 10] + cv::Point2d(3, -3));
  }
  GuidedMatchOptions o;
  o.radius_px = 8;
  o.min_similarity = 0.9;
  o.max_distance_ratio = 1.0;
  std::vector<Correspondence> c = MatchGuided(view_desc, predicted, grid, o);
  ASSERT_EQ(c.size(), 20u);
  for (const Correspondence& m : c) {
    EXPECT_EQ(m.frame_index, m.view_index * 10);
    EXPECT_NEAR(m.similarity, 1.0, 1e-5);
  }
  // Predicted 30 px away: out of the radius, nothing.
  for (cv::Point2d& p : predicted) p += cv::Point2d(30, 0);
  EXPECT_TRUE(MatchGuided(view_desc, predicted, grid, o).empty());
}

TEST(MatchGuidedTest, TheBarAndTheDistinctivenessTestApply) {
  // Two frame features at the same place: the view's feature copies the first; the second is
  // a near copy, so the pair is not distinctive.
  cv::Mat frame_desc = RandomDescriptors(2, 4);
  frame_desc.row(0).copyTo(frame_desc.row(1));
  frame_desc.at<uchar>(0, 0) = 100;
  frame_desc.at<uchar>(1, 0) = 164;
  const FrameGrid grid({{100, 100}, {102, 100}}, frame_desc, 12.0);
  // The view's feature lies halfway between the two: equally close to both.
  cv::Mat view_desc = frame_desc.row(0).clone();
  view_desc.at<uchar>(0, 0) = 132;
  GuidedMatchOptions o;
  o.radius_px = 5;
  o.min_similarity = 0.8;
  o.max_distance_ratio = 1.0;
  EXPECT_EQ(MatchGuided(view_desc, {{101, 100}}, grid, o).size(), 1u);
  o.max_distance_ratio = 0.8;
  EXPECT_TRUE(MatchGuided(view_desc, {{101, 100}}, grid, o).empty());
  // An unrelated view descriptor falls below the similarity bar.
  o.max_distance_ratio = 1.0;
  o.min_similarity = 0.95;
  EXPECT_TRUE(MatchGuided(RandomDescriptors(1, 5), {{101, 100}}, grid, o).empty());
}

}  // namespace
}  // namespace reacq
