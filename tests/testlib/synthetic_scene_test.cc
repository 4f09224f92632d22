// Self-tests of the synthetic-scene generator: the ground truth it returns must describe the
// pixels it renders, and the same seeds must give the same pixels.
#include "tests/testlib/synthetic_scene.h"

#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace reacq::testing {
namespace {

cv::Point2d P(const Homography& h, const cv::Point2d& p) {
  const cv::Vec3d v = h * cv::Vec3d(p.x, p.y, 1.0);
  return {v[0] / v[2], v[1] / v[2]};
}

TEST(SyntheticSceneTest, TextureIsDeterministicPerSeedAndDiffersAcrossSeeds) {
  const cv::Mat a = MakeTexture(300, 200, 5);
  const cv::Mat b = MakeTexture(300, 200, 5);
  const cv::Mat c = MakeTexture(300, 200, 6);
  ASSERT_EQ(a.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1) / a.total(), 20.0);
}

TEST(SyntheticSceneTest, TextureHasManySiftKeypoints) {
  const cv::Mat t = MakeTexture(320, 240, 3);
  std::vector<cv::KeyPoint> kp;
  cv::SIFT::create()->detect(t, kp);
  EXPECT_GT(kp.size(), 300u);
}

TEST(SyntheticSceneTest, RenderingDoesNotModifyTheTexture) {
  // Regression: the anti-aliasing blur once wrote into the caller's texture.
  const cv::Mat t = MakeTexture(300, 200, 9);
  const cv::Mat copy = t.clone();
  cv::Mat frame = MakeClutter(320, 240, 1);
  RenderPlane(t, SimilarityAbout(0.3, 20, {150, 100}, {160, 120}), &frame);
  EXPECT_EQ(cv::norm(t, copy, cv::NORM_INF), 0.0);
}

TEST(SyntheticSceneTest, SceneMatchesItsGroundTruth) {
  // Under a pure 1:1 translation the rendered frame equals the texture, shifted.
  const cv::Mat t = MakeTexture(200, 150, 4);
  SceneOptions o;
  o.frame_from_texture = Translation(100, 80);
  const Scene s = MakeScene(t, DefaultGesture(200, 150), o);
  const cv::Mat roi = s.image(cv::Rect(110, 90, 180, 130));
  const cv::Mat src = t(cv::Rect(10, 10, 180, 130));
  EXPECT_LE(cv::norm(roi, src, cv::NORM_INF), 1.0);
  ASSERT_EQ(s.true_polygon.size(), 6u);
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(s.true_polygon[i].x, s.gesture_texture[i].x + 100, 1e-9);
    EXPECT_NEAR(s.true_polygon[i].y, s.gesture_texture[i].y + 80, 1e-9);
  }
}

TEST(SyntheticSceneTest, TeachFrameGestureIsTheTextureGestureMapped) {
  const cv::Mat t = MakeTexture(400, 300, 4);
  TeachFrameOptions o;
  o.scale = 0.5;
  const TeachFrame tf = MakeTeachFrame(t, DefaultGesture(400, 300), o);
  ASSERT_EQ(tf.image.size(), cv::Size(640, 480));
  ASSERT_EQ(tf.gesture_teach.size(), tf.gesture_texture.size());
  for (size_t i = 0; i < tf.gesture_teach.size(); ++i) {
    const cv::Point2d expected = P(tf.teach_from_texture, tf.gesture_texture[i]);
    EXPECT_NEAR(tf.gesture_teach[i].x, expected.x, 1e-9);
    EXPECT_NEAR(tf.gesture_teach[i].y, expected.y, 1e-9);
  }
  // The texture centre lands on the frame centre.
  const cv::Point2d c = P(tf.teach_from_texture, {200, 150});
  EXPECT_NEAR(c.x, 320, 1e-9);
  EXPECT_NEAR(c.y, 240, 1e-9);
}

TEST(SyntheticSceneTest, SimilarityAboutRotatesAndScalesAboutTheCentre) {
  const Homography h = SimilarityAbout(2.0, 90.0, {10, 10}, {100, 50});
  const cv::Point2d c = P(h, {10, 10});
  EXPECT_NEAR(c.x, 100, 1e-9);
  EXPECT_NEAR(c.y, 50, 1e-9);
  // +x in the texture goes to -y on screen (counter-clockwise as seen, y down).
  const cv::Point2d q = P(h, {11, 10});
  EXPECT_NEAR(q.x, 100, 1e-9);
  EXPECT_NEAR(q.y, 48, 1e-9);
}

TEST(SyntheticSceneTest, TiltKeepsTheCentreAndForeshortens) {
  const Homography h = TiltAbout(40.0, 0.0, 600.0, {320, 240});
  const cv::Point2d c = P(h, {320, 240});
  EXPECT_NEAR(c.x, 320, 1e-9);
  EXPECT_NEAR(c.y, 240, 1e-9);
  const double width = P(h, {420, 240}).x - P(h, {220, 240}).x;
  EXPECT_LT(width, 200 * 0.85);
  EXPECT_GT(width, 200 * 0.6);
}

TEST(SyntheticSceneTest, DistortedSceneGroundTruthFollowsTheLens) {
  // A bright dot at a known texture point must appear where the distorted ground truth says.
  cv::Mat t(200, 200, CV_8UC3, cv::Scalar::all(0));
  cv::circle(t, {20, 20}, 3, cv::Scalar::all(255), cv::FILLED, cv::LINE_AA);
  CameraCalibration cam;
  cam.fx = cam.fy = 400;
  cam.cx = 320;
  cam.cy = 240;
  cam.distortion = {-0.3, 0.1, 0, 0, 0};
  SceneOptions o;
  o.frame_from_texture = SimilarityAbout(2.0, 0, {100, 100}, {320, 240});
  o.camera = cam;
  const Scene s = MakeScene(t, {{20, 20}, {180, 20}, {180, 180}}, o);
  cv::Mat grey;
  cv::cvtColor(s.image, grey, cv::COLOR_BGR2GRAY);
  // Only the dot is bright inside the plane (clutter lies outside it): its centroid.
  const cv::Rect plane_box(150, 80, 140, 140);
  const cv::Moments m = cv::moments(grey(plane_box) > 200, true);
  ASSERT_GT(m.m00, 10);
  const cv::Point2d found(m.m10 / m.m00 + plane_box.x, m.m01 / m.m00 + plane_box.y);
  EXPECT_LT(cv::norm(found - s.true_polygon[0]), 0.5)
      << "found " << found << " expected " << s.true_polygon[0];
  // Barrel distortion pulls the corner towards the centre.
  const cv::Point2d ideal = P(o.frame_from_texture, {20, 20});
  EXPECT_GT(cv::norm(ideal - cv::Point2d(320, 240)), cv::norm(s.true_polygon[0] - cv::Point2d(320, 240)) + 3);
}

TEST(SyntheticSceneTest, CornerErrorHelpers) {
  const Polygon a = {{0, 0}, {10, 0}, {10, 10}};
  const Polygon b = {{3, 4}, {10, 0}, {10, 10}};
  EXPECT_DOUBLE_EQ(MeanCornerError(a, b), 5.0 / 3.0);
  EXPECT_DOUBLE_EQ(MaxCornerError(a, b), 5.0);
  EXPECT_TRUE(std::isinf(MeanCornerError(a, {{0, 0}})));
  EXPECT_DOUBLE_EQ(HomographyCornerError(Translation(1, 0), Homography::eye(), a), 1.0);
}

TEST(SyntheticSceneTest, ApproachGrowsGeometricallyToTheEndScale) {
  ApproachOptions o;
  o.num_frames = 40;
  const std::vector<ApproachStep> plan = PlanApproach({600, 450}, 0.2, o);
  ASSERT_EQ(plan.size(), 40u);
  EXPECT_NEAR(plan.front().relative_scale, 1.0, 1e-12);
  EXPECT_NEAR(plan.back().relative_scale, 4.0, 1e-12);
  for (size_t k = 1; k < plan.size(); ++k) {
    EXPECT_NEAR(plan[k].relative_scale / plan[k - 1].relative_scale, std::pow(4.0, 1.0 / 39), 1e-9);
  }
}

}  // namespace
}  // namespace reacq::testing
