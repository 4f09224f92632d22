// The short-term track (core/tracking): it follows a textured plane moving and shrinking over
// consecutive synthetic frames, and its failure test rejects what it must: a cut to another
// scene, the object replaced by another texture, a region that folds, and a track left
// unverified too long. The appearance bridge carries an object moving into a shadow and nothing
// else it is shown: not a still object under a passing shadow, not one turning into another at
// constant brightness, not a region that stopped moving apart from the scene, not past its time.
#include "core/tracking/track.h"

#include <gtest/gtest.h>

#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "core/tracking/backend.h"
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

TEST_F(TrackTest, ARegionWhoseAppearanceChangedAtOnceSinceThePreviousFrameEnds) {
  // The region still matches the verified appearance, but not what the track showed on its
  // previous frame: between two frames it moved from something else onto this (a box tracker
  // sliding over the scene, an occluder leaving). The same frame with a consistent previous
  // patch passes.
  Homography h;
  const cv::Mat other = Scene(MakeTexture(400, 300, 4242), background_, 0.5, {320, 240}, &h);
  const TrackFrame current = MakeTrackFrame(teach_image_, Ns(1), options_);
  Track jumped = track_;
  jumped.previous_appearance =
      WarpAppearance(MakeTrackFrame(other, 0, options_).grey, Homography::eye(), gesture_);
  const TrackPrediction refused = PredictTrack(jumped, current, camera_, kW, kH, options_);
  EXPECT_FALSE(refused.ok);
  EXPECT_EQ(refused.check, "appearance");
  EXPECT_NE(refused.reason.find("previous frame"), std::string::npos) << refused.reason;
  EXPECT_GE(refused.ncc, options_.min_ncc);
  const TrackPrediction kept = PredictTrack(track_, current, camera_, kW, kH, options_);
  EXPECT_TRUE(kept.ok) << kept.reason;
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

// The appearance bridge (TrackOptions::bridge_max_s). The object starts left of centre; a shadow
// (the frame's grey times `shadow_gain`) covers the frame right of `shadow_x`, fixed in the world
// or sweeping left over it.
class TrackBridgeTest : public ::testing::Test {
 protected:
  cv::Mat Frame(const cv::Mat& texture, cv::Point2d at, double shadow_x, double shadow_gain,
                Homography* frame_from_texture) const {
    cv::Mat image = Scene(texture, background_, 0.5, at, frame_from_texture);
    // A soft edge: the gain falls linearly over kPenumbra px.
    for (int x = std::max(0, static_cast<int>(shadow_x)); x < kW; ++x) {
      const double gain = 1.0 - (1.0 - shadow_gain) * std::min(1.0, (x - shadow_x) / kPenumbra);
      cv::Mat column = image.col(x);
      column.convertTo(column, -1, gain);
    }
    return image;
  }
  void Seed(const cv::Mat& image) {
    track_.object_id = 1;
    Homography h;
    (void)Scene(texture_, background_, 0.5, kStart, &h);
    track_.teach_gesture_undistorted = Apply(h, Polygon{{20, 20}, {380, 20}, {380, 280}, {20, 280}});
    SeedTrack(&track_, MakeTrackFrame(image, 0, options_), camera_, Homography::eye(), options_);
  }
  // One frame: predicts, advances on success, and returns the prediction.
  TrackPrediction Step(const cv::Mat& image, int f) {
    const TrackFrame current = MakeTrackFrame(image, Ns(f), options_);
    TrackPrediction p = PredictTrack(track_, current, camera_, kW, kH, options_);
    if (p.ok) AdvanceTrack(&track_, p, current, options_);
    return p;
  }

  const cv::Point2d kStart{200, 240};
  static constexpr double kPenumbra = 40.0;
  cv::Mat texture_ = MakeTexture(400, 300, 7);
  cv::Mat background_ = Background(99);
  TrackOptions options_;
  CameraCalibration camera_;
  Track track_;
};

TEST_F(TrackBridgeTest, CarriesAnObjectMovingIntoAShadowTheNccTestAloneLoses) {
  // The object drives right, 6 px a frame, into a shadow fixed in the world at x = 330 (a
  // footbridge's): over 40 frames more and more of it is dark, as otb_car4's car.
  auto run = [&](int* bridged, std::string* lost) {
    track_ = Track();
    Homography h;
    Seed(Frame(texture_, kStart, 330, 0.25, &h));
    *bridged = 0;
    for (int f = 1; f <= 40; ++f) {
      const cv::Point2d at(kStart.x + 6.0 * f, kStart.y);
      const TrackPrediction p = Step(Frame(texture_, at, 330, 0.25, &h), f);
      if (!p.ok) {
        *lost = "frame " + std::to_string(f) + ": " + p.reason;
        return;
      }
      const Polygon truth = Apply(h, Polygon{{20, 20}, {380, 20}, {380, 280}, {20, 280}});
      EXPECT_GT(BoxIoU(BoundingBox(p.polygon), BoundingBox(truth)), 0.8) << "frame " << f;
      *bridged += p.bridged ? 1 : 0;
    }
  };
  int bridged = 0;
  std::string lost;
  run(&bridged, &lost);
  EXPECT_TRUE(lost.empty()) << lost;
  EXPECT_GT(bridged, 0);
  options_.bridge_max_s = 0.0;  // without the bridge, the appearance test ends the track
  run(&bridged, &lost);
  EXPECT_NE(lost.find("appearance NCC"), std::string::npos) << lost;
}

TEST_F(TrackBridgeTest, EndsAfterBridgeMaxSecondsSinceTheAppearanceMatched) {
  options_.bridge_max_s = 0.2;  // 6 frames at 30 Hz
  Homography h;
  Seed(Frame(texture_, kStart, 330, 0.25, &h));
  int bridged = 0;
  std::string lost;
  for (int f = 1; f <= 40 && lost.empty(); ++f) {
    const TrackPrediction p =
        Step(Frame(texture_, {kStart.x + 6.0 * f, kStart.y}, 330, 0.25, &h), f);
    bridged += p.bridged ? 1 : 0;
    if (!p.ok) lost = p.reason;
  }
  EXPECT_GE(bridged, 5);
  EXPECT_LE(bridged, 6);
  EXPECT_NE(lost.find("s since it matched (bridge 0.2 s)"), std::string::npos) << lost;
}

TEST_F(TrackBridgeTest, EndsOnceTheRegionStopsMovingApartFromItsSurroundings) {
  // As above, but the object stops under the shadow's edge at frame 25. It has moved 150 px
  // against the scene, but over the ring's window (the last K to 2K frames, K =
  // bridge_motion_frames) the ring moves with it again: after at most 2K frames nothing
  // shows that the region is the object rather than a patch of the scene it slipped onto. A
  // ring anchored once would show the old motion for good (the bridge's time limit is lifted
  // here so that only the ring can end it).
  options_.bridge_max_s = 100.0;
  const int k = options_.bridge_motion_frames;
  Homography h;
  Seed(Frame(texture_, kStart, 330, 0.25, &h));
  int lost_at = 0;
  std::string lost;
  for (int f = 1; f <= 25 + 3 * k && lost.empty(); ++f) {
    const cv::Point2d at(kStart.x + 6.0 * std::min(f, 25), kStart.y);
    const TrackPrediction p = Step(Frame(texture_, at, 330, 0.25, &h), f);
    if (!p.ok) {
      lost_at = f;
      lost = p.reason;
    }
    if (f == 25) {
      EXPECT_TRUE(p.bridged) << "moving into the shadow: " << p.reason;
    }
  }
  EXPECT_GT(lost_at, 25);
  EXPECT_LE(lost_at, 25 + 2 * k);
  EXPECT_NE(lost.find("ring corners move with the region"), std::string::npos) << lost;
}

TEST_F(TrackBridgeTest, AStillObjectUnderAPassingShadowIsNotBridged) {
  // The camera and the object are still; a shadow sweeps left over both, 8 px a frame. The
  // change is photometric, but the ring moves with the region: nothing shows the region is
  // the object rather than a patch of the scene.
  Homography h;
  Seed(Frame(texture_, kStart, kW, 1.0, &h));
  std::string lost;
  for (int f = 1; f <= 40 && lost.empty(); ++f) {
    const TrackPrediction p = Step(Frame(texture_, kStart, 330 - 8.0 * std::max(0, f - 12), 0.25, &h), f);
    EXPECT_FALSE(p.bridged) << "frame " << f;
    if (!p.ok) lost = p.reason;
  }
  EXPECT_NE(lost.find("ring corners move with the region"), std::string::npos) << lost;
}

TEST_F(TrackBridgeTest, AnObjectTurningIntoAnotherWithoutAShadowIsNotBridged) {
  // The object moves right and, from frame 12, fades into another texture (10% a frame) at
  // the same brightness: the appearance drifts from frame to frame, but not photometrically.
  const cv::Mat other = MakeTexture(400, 300, 4242);
  Homography h;
  Seed(Frame(texture_, kStart, kW, 1.0, &h));
  std::string lost;
  for (int f = 1; f <= 30 && lost.empty(); ++f) {
    const double w = std::clamp((f - 12) * 0.1, 0.0, 1.0);
    cv::Mat blend;
    cv::addWeighted(texture_, 1.0 - w, other, w, 0.0, blend);
    const TrackPrediction p = Step(Frame(blend, {kStart.x + 6.0 * f, kStart.y}, kW, 1.0, &h), f);
    EXPECT_FALSE(p.bridged) << "frame " << f;
    if (!p.ok) lost = p.reason;
  }
  EXPECT_NE(lost.find("nothing shows a photometric change"), std::string::npos) << lost;
}

TEST(NormaliseLocalContrastTest, AGainOnPartOfTheFrameLeavesItAlmostUnchanged) {
  const cv::Mat g = [] {
    cv::Mat t = MakeTexture(kW, kH, 5), grey;
    cv::cvtColor(t, grey, cv::COLOR_BGR2GRAY);
    return grey;
  }();
  cv::Mat shaded = g.clone();
  shaded(cv::Rect(0, 0, kW / 2, kH)).convertTo(shaded(cv::Rect(0, 0, kW / 2, kH)), -1, 0.3);
  const cv::Mat a = NormaliseLocalContrast(g, 15), b = NormaliseLocalContrast(shaded, 15);
  // Away from the shadow's edge (a window either side), the normalised frames agree to within a
  // few levels where the raw ones differ by 70% of the grey.
  const cv::Rect left(0, 0, kW / 2 - 16, kH);
  cv::Mat diff;
  cv::absdiff(a(left), b(left), diff);
  EXPECT_LT(cv::mean(diff)[0], 5.0);
  cv::absdiff(g(left), shaded(left), diff);
  EXPECT_GT(cv::mean(diff)[0], 30.0);
}

// NormalisedFrames: the Lucas-Kanade fallback's pyramids are built once per frame for every
// track that needs them. Two tracks of one object, seeded on one frame, predicted on the next
// under a gain of 0.3 (raw Lucas-Kanade fails, both fall back): with a shared cache two pyramids
// are built (the two frames) and the predictions are those each gets with a cache of its own.
TEST_F(TrackTest, TheFallbacksNormalisedPyramidsAreBuiltOncePerFrameForAllTracks) {
  Homography h;
  cv::Mat next = Scene(texture_, background_, 0.5, {326, 240}, &h);
  next.convertTo(next, -1, 0.3);
  const TrackFrame current = MakeTrackFrame(next, Ns(1), options_);
  Track second = track_;
  NormalisedFrames shared;
  const TrackPrediction a = PredictTrack(track_, current, camera_, kW, kH, options_, &shared);
  const TrackPrediction b = PredictTrack(second, current, camera_, kW, kH, options_, &shared);
  ASSERT_TRUE(a.normalised) << a.reason << " (raw Lucas-Kanade must fail for this test)";
  ASSERT_TRUE(b.normalised) << b.reason;
  EXPECT_EQ(shared.built(), 2);
  NormalisedFrames own;
  Track third = second;
  third.frame = track_.frame;
  const TrackPrediction c = PredictTrack(third, current, camera_, kW, kH, options_, &own);
  EXPECT_EQ(own.built(), 2);
  ASSERT_EQ(c.polygon.size(), b.polygon.size());
  for (size_t i = 0; i < c.polygon.size(); ++i) {
    EXPECT_DOUBLE_EQ(c.polygon[i].x, b.polygon[i].x);
    EXPECT_DOUBLE_EQ(c.polygon[i].y, b.polygon[i].y);
  }
  EXPECT_EQ(a.ok, b.ok);
}

// track_method auto: each track chooses at its seed, by the corners its region holds, Lucas-Kanade
// (a region with plenty to follow) or CSRT (a small one, where Lucas-Kanade would lose it).
TEST_F(TrackTest, AutoFollowsARegionWithManyCornersWithLucasKanade) {
  TrackOptions options = options_;
  options.method = "auto";
  ASSERT_TRUE(options.Check().ok() || !HaveCsrtBackend());
  Track t;
  t.object_id = 1;
  t.teach_gesture_undistorted = gesture_;
  SeedTrack(&t, MakeTrackFrame(teach_image_, 0, options), camera_, Homography::eye(), options);
  ASSERT_GE(static_cast<int>(t.points.size()), 2 * options.min_points);
  EXPECT_STREQ(BackendOf(t, options).name(), "lk");
}

TEST_F(TrackTest, AutoFollowsASmallRegionWithCsrtAcrossTheRobotsSteps) {
  if (!HaveCsrtBackend()) GTEST_SKIP() << "no OpenCV tracking module in this build";
  TrackOptions options = options_;
  options.method = "auto";
  // The object at 0.08 of the texture (32 x 24 px): a handful of corners inside the region.
  const Polygon texture_box{{20, 20}, {380, 20}, {380, 280}, {20, 280}};
  Homography h;
  const cv::Mat first = Scene(texture_, background_, 0.08, {200, 200}, &h);
  Track t;
  t.object_id = 2;
  t.teach_gesture_undistorted = Apply(h, texture_box);
  SeedTrack(&t, MakeTrackFrame(first, 0, options), camera_, Homography::eye(), options);
  ASSERT_LT(static_cast<int>(t.points.size()), 2 * options.min_points);
  ASSERT_STREQ(BackendOf(t, options).name(), "csrt");
  // Lucas-Kanade alone cannot seed a track there; the same region under lk has no prediction.
  Track lk = t;
  lk.backend = nullptr;
  // At the robot's rate (0.4 s steps), the object drifts 6 px a step and recedes 2% a step.
  for (int step = 1; step <= 8; ++step) {
    Homography frame_from_texture;
    const cv::Mat image = Scene(texture_, background_, 0.08 * std::pow(0.98, step),
                                {200.0 + 6.0 * step, 200.0 + 2.0 * step}, &frame_from_texture);
    const TrackFrame current = MakeTrackFrame(image, step * 400'000'000LL, options);
    const TrackPrediction p = PredictTrack(t, current, camera_, kW, kH, options);
    ASSERT_TRUE(p.ok) << "step " << step << ": " << p.reason;
    const double iou =
        BoxIoU(BoundingBox(p.polygon), BoundingBox(Apply(frame_from_texture, texture_box)));
    EXPECT_GT(iou, 0.6) << "step " << step;
    AdvanceTrack(&t, p, current, options);
    if (step == 1) {
      EXPECT_FALSE(PredictTrack(lk, current, camera_, kW, kH, options_).ok);
    }
  }
}

TEST(TrackOptionsTest, ChecksNameTheBadField) {
  EXPECT_TRUE(TrackOptions().Check().ok());
  // Each bad value, set alone on the defaults, and the field the error must name.
  const std::vector<std::pair<void (*)(TrackOptions*), std::string>> cases = {
      {[](TrackOptions* o) { o->motion = "rigid"; }, "track_motion"},
      {[](TrackOptions* o) { o->min_points = 2; }, "track_min_points"},
      {[](TrackOptions* o) { o->reacquire_every_n = 0; }, "reacquire_every_n"},
      {[](TrackOptions* o) { o->normalise_window_px = 2; }, "track_normalise_window_px"},
      {[](TrackOptions* o) { o->bridge_max_s = -1; }, "track_bridge_max_s"},
      {[](TrackOptions* o) { o->bridge_max_ring_explained = 1.5; },
       "track_bridge_max_ring_explained"},
      {[](TrackOptions* o) { o->bridge_min_ncc_previous = 2; }, "track_bridge_min_ncc_previous"},
      {[](TrackOptions* o) { o->bridge_min_ncc_normalised = -2; },
       "track_bridge_min_ncc_normalised"},
      {[](TrackOptions* o) { o->bridge_motion_frames = 0; }, "track_bridge_motion_frames"},
      {[](TrackOptions* o) { o->bridge_min_ring_points = 0; }, "track_bridge_min_ring_points"},
      // below bridge_min_ring_points
      {[](TrackOptions* o) { o->ring_max_points = 10; }, "track_ring_max_points"},
  };
  for (const auto& [make_bad, field] : cases) {
    TrackOptions o;
    make_bad(&o);
    EXPECT_NE(o.Check().message().find(field), std::string::npos) << field;
  }
}

}  // namespace
}  // namespace reacq
