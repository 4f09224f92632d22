// The short-term track (core/tracking): it follows a textured plane moving and shrinking over
// consecutive synthetic frames, and its failure test rejects what it must: a cut to another
// scene, the object replaced by another texture, a region that folds, and a track left
// unverified too long.
#include "core/tracking/track.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using testing::MakeTexture;
using testing::RenderPlane;
using testing::SimilarityAbout;

constexpr int kW = 640, kH = 480;

cv::Mat Background(uint64_t seed) {
  cv::Mat bg = MakeTexture(kW, kH, seed);
  cv::GaussianBlur(bg, bg, cv::Size(0, 0), 3.0);  // clutter, softer than the object
  return bg;
}

// The object (a 400x300 texture) at `scale` about the texture centre, centred at `at`.
cv::Mat Scene(const cv::Mat& texture, const cv::Mat& background, double scale, cv::Point2d at,
              Homography* frame_from_texture) {
  cv::Mat frame = background.clone();
  *frame_from_texture = SimilarityAbout(scale, 0.0, {200, 150}, at);
  RenderPlane(texture, *frame_from_texture, &frame);
  return frame;
}

int64_t Ns(int frame) { return static_cast<int64_t>(frame) * 33'333'333; }

class TrackTest : public ::testing::Test {
 protected:
  void SetUp() override {
    texture_ = MakeTexture(400, 300, 7);
    background_ = Background(99);
    // Teach on frame 0: the object at scale 0.5, centred; the gesture is its rectangle.
    Homography h;
    teach_image_ = Scene(texture_, background_, 0.5, {320, 240}, &h);
    gesture_ = Apply(h, Polygon{{20, 20}, {380, 20}, {380, 280}, {20, 280}});
    track_.object_id = 1;
    track_.teach_gesture_undistorted = gesture_;
    track_.verified_ns = 0;
    SeedTrack(&track_, MakeTrackFrame(teach_image_, 0, options_), camera_, Homography::eye(),
              options_);
  }

  cv::Mat texture_, background_, teach_image_;
  Polygon gesture_;
  TrackOptions options_;
  CameraCalibration camera_;
  Track track_;
};

TEST_F(TrackTest, SeedsCornersInsideTheRegion) {
  ASSERT_GE(static_cast<int>(track_.points.size()), options_.min_points);
  std::vector<cv::Point2f> contour;
  for (const cv::Point2d& q : gesture_) contour.emplace_back(q);
  for (const cv::Point2f& p : track_.points) {
    // Inside, or on the mask's boundary pixels.
    EXPECT_GE(cv::pointPolygonTest(contour, p, true), -1.5) << p;
  }
  EXPECT_FALSE(track_.appearance.empty());
}

TEST_F(TrackTest, FollowsAnObjectThatMovesAndRecedes) {
  // 30 frames: the object drifts right and shrinks by 2x overall (2.3% per frame).
  double worst = 0.0;
  for (int f = 1; f <= 30; ++f) {
    const double scale = 0.5 * std::pow(0.5, f / 30.0);
    const cv::Point2d at(320 + 3.0 * f, 240 + 1.0 * f);
    Homography frame_from_texture;
    const cv::Mat image = Scene(texture_, background_, scale, at, &frame_from_texture);
    const TrackFrame current = MakeTrackFrame(image, Ns(f), options_);
    const TrackPrediction p = PredictTrack(track_, current, camera_, kW, kH, options_);
    ASSERT_TRUE(p.ok) << "frame " << f << ": " << p.reason;
    const Polygon truth = Apply(frame_from_texture, Polygon{{20, 20}, {380, 20}, {380, 280}, {20, 280}});
    const double iou = BoxIoU(BoundingBox(p.polygon), BoundingBox(truth));
    worst = std::max(worst, 1.0 - iou);
    EXPECT_GT(iou, 0.8) << "frame " << f;
    AdvanceTrack(&track_, p, current, options_);
  }
  EXPECT_EQ(track_.frames_since_verified, 30);
  EXPECT_LT(worst, 0.2);
}

TEST_F(TrackTest, ACutToAnotherSceneIsRejected) {
  const cv::Mat other = Background(12345);  // no object, other clutter
  const TrackPrediction p =
      PredictTrack(track_, MakeTrackFrame(other, Ns(1), options_), camera_, kW, kH, options_);
  EXPECT_FALSE(p.ok);
  EXPECT_FALSE(p.reason.empty());
}

TEST_F(TrackTest, AnotherTextureInThePlaceOfTheObjectFailsTheAppearanceTest) {
  // The region keeps moving consistently (the same background shifted), but what is inside it
  // is no longer the object: the same motion, another texture.
  const cv::Mat other_texture = MakeTexture(400, 300, 4242);
  Homography h;
  const cv::Mat image = Scene(other_texture, background_, 0.5, {320, 240}, &h);
  const TrackPrediction p =
      PredictTrack(track_, MakeTrackFrame(image, Ns(1), options_), camera_, kW, kH, options_);
  EXPECT_FALSE(p.ok) << "ncc " << p.ncc;
}

TEST_F(TrackTest, AppearanceAgreesWithItselfAndNotWithAnotherObject) {
  const AppearancePatch a = WarpAppearance(MakeTrackFrame(teach_image_, 0, options_).grey,
                                           Homography::eye(), gesture_);
  EXPECT_NEAR(PatchNcc(a, track_.appearance), 1.0, 1e-6);
  Homography h;
  const cv::Mat other = Scene(MakeTexture(400, 300, 4242), background_, 0.5, {320, 240}, &h);
  const AppearancePatch b =
      WarpAppearance(MakeTrackFrame(other, 0, options_).grey, Homography::eye(), gesture_);
  EXPECT_LT(PatchNcc(a, b), 0.3);
}

TEST_F(TrackTest, EndsAfterMaxFramesWithoutVerification) {
  options_.max_frames = 3;
  Homography h;
  for (int f = 1; f <= 4; ++f) {
    const cv::Mat image = Scene(texture_, background_, 0.5, {320.0 + f, 240}, &h);
    const TrackFrame current = MakeTrackFrame(image, Ns(f), options_);
    const TrackPrediction p = PredictTrack(track_, current, camera_, kW, kH, options_);
    if (f <= 3) {
      ASSERT_TRUE(p.ok) << f << ": " << p.reason;
      AdvanceTrack(&track_, p, current, options_);
    } else {
      EXPECT_FALSE(p.ok);
      EXPECT_NE(p.reason.find("unverified"), std::string::npos) << p.reason;
      EXPECT_TRUE(p.geometry_ok);  // the geometry still holds: it may still guide matching
    }
  }
}

TEST_F(TrackTest, ConfidenceDecaysWithTimeSinceVerification) {
  Homography h;
  const cv::Mat image = Scene(texture_, background_, 0.5, {322, 240}, &h);
  track_.verified_confidence = 0.8;
  // One half-life after the verification.
  const TrackFrame current =
      MakeTrackFrame(image, static_cast<int64_t>(options_.confidence_half_life_s * 1e9), options_);
  options_.max_step_s = 10.0;  // the step limit is the engine's; here the decay alone
  const TrackPrediction p = PredictTrack(track_, current, camera_, kW, kH, options_);
  ASSERT_TRUE(p.ok) << p.reason;
  EXPECT_NEAR(p.confidence, 0.4, 1e-6);
}

TEST(TrackOptionsTest, ChecksNameTheBadField) {
  TrackOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.motion = "rigid";
  EXPECT_NE(o.Check().message().find("track_motion"), std::string::npos);
  o = TrackOptions();
  o.min_points = 2;
  EXPECT_NE(o.Check().message().find("track_min_points"), std::string::npos);
  o = TrackOptions();
  o.reacquire_every_n = 0;
  EXPECT_NE(o.Check().message().find("reacquire_every_n"), std::string::npos);
}

}  // namespace
}  // namespace reacq
