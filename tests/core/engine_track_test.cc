// core/engine with tracking between reacquisitions (ALGORITHM.md "Between reacquisitions"): a
// verified detection starts the track; on a consecutive frame where reacquisition fails (heavy
// blur) the track reports the object, marked TRACKED, with a decayed confidence, and that result
// neither updates last-seen nor adds a view; a cut (a gap in time) ends the track; the paper
// preset has none; a gesture too poor for a model is taught trackable-only. Issue 11: a weak
// first sight starts no track, a guided verification adds a view only on a track verified
// globally at the drift guards, and the weak-evidence tests apply to the engine's hypotheses.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <optional>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/engine/reacquirer.h"
#include "core/store/object_store.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::StatusIs;
using ::testing::HasSubstr;

constexpr int kTexW = testing::kObjectTextureWidth, kTexH = testing::kObjectTextureHeight;
constexpr int64_t kFrameNs = 33'333'333;  // 30 fps

const cv::Mat& Texture() { return testing::ObjectTexture(1); }
const Polygon& Gesture() { return testing::ObjectGesture(); }

// The object at 0.4 (the teach scale) shifted by `dx` px, optionally blurred.
testing::Scene SceneAt(double dx, double blur_sigma, double contrast = 1.0) {
  testing::SceneOptions o;
  o.frame_from_texture =
      testing::SimilarityAbout(0.4, 0.0, {kTexW / 2.0, kTexH / 2.0}, {320.0 + dx, 240.0});
  o.photometric.noise_sigma = 2.0;
  o.photometric.blur_sigma = blur_sigma;
  o.photometric.contrast = contrast;
  o.photometric.brightness = 128.0 * (1.0 - contrast);
  return testing::MakeScene(Texture(), Gesture(), o);
}

Frame FrameOf(const testing::Scene& s, int index) {
  Frame f;
  f.image = s.image;
  f.timestamp_ns = index * kFrameNs;
  f.camera_id = "front";
  return f;
}

class EngineTrackTest : public ::testing::Test {
 protected:
  void Init(const EngineOptions& options) {
    auto engine = Reacquirer::Create(options, &store_);
    ASSERT_TRUE(engine.ok()) << engine.status().ToString();
    engine_ = std::move(engine).value();
    testing::TeachFrameOptions t;
    t.scale = 0.4;
    teach_ = testing::MakeTeachFrame(Texture(), Gesture(), t);
    Frame f;
    f.image = teach_.image;
    f.timestamp_ns = 0;
    f.camera_id = "front";
    auto taught = engine_->Teach(f, teach_.gesture_teach, "poster");
    ASSERT_TRUE(taught.ok()) << taught.status().ToString();
    id_ = taught->object_id;
  }

  // Another engine with `options`, the poster taught into it on camera "front" at t = 0; null
  // (with a failure) when that fails. Init must have run (for teach_).
  std::unique_ptr<Reacquirer> TaughtEngine(const EngineOptions& options) {
    auto engine = Reacquirer::Create(options);
    EXPECT_TRUE(engine.ok()) << engine.status().ToString();
    if (!engine.ok()) return nullptr;
    Frame tf;
    tf.image = teach_.image;
    tf.camera_id = "front";
    auto taught = (*engine)->Teach(tf, teach_.gesture_teach, "poster");
    EXPECT_TRUE(taught.ok()) << taught.status().ToString();
    if (!taught.ok()) return nullptr;
    return std::move(engine).value();
  }

  // The poster approached over 12 frames from `first_frame` on (scale 0.4 growing 3% a frame,
  // turned `yaw_deg` about the vertical), taught into an engine with `options` whose global drift
  // guards are out of reach (100,000 inliers) and whose guided scale step is 1.1: the views
  // added, each expected guided; -1 when the engine could not be made.
  // guided_min_frame_gap is `gap` (0: the default 30 would allow none in 12 frames).
  int GuidedViewsOnApproach(EngineOptions options, int first_frame, double yaw_deg = 0.0,
                            int gap = 0) {
    options.augmentation.min_inliers_for_new_view = 100000;
    options.track.guided_h_min = 1.1;
    options.track.guided_min_frame_gap = gap;
    std::unique_ptr<Reacquirer> engine = TaughtEngine(options);
    if (!engine) return -1;
    int views = 0;
    for (int i = 0; i < 12; ++i) {
      testing::SceneOptions o;
      const double scale = 0.4 * std::pow(1.03, i);
      const cv::Point2d at(320.0 + i, 240.0);
      o.frame_from_texture = testing::SimilarityAbout(scale, 0.0, {kTexW / 2.0, kTexH / 2.0}, at);
      if (yaw_deg != 0.0) {
        o.frame_from_texture = testing::TiltAbout(yaw_deg, 0.0, 800.0, at) * o.frame_from_texture;
      }
      o.photometric.noise_sigma = 2.0;
      auto r =
          engine->Detect(FrameOf(testing::MakeScene(Texture(), Gesture(), o), first_frame + i));
      EXPECT_TRUE(r.ok());
      if (!r.ok()) continue;
      for (const ViewAdded& v : r->views_added) {
        EXPECT_TRUE(v.guided) << "the global guards are out of reach";
        ++views;
      }
    }
    return views;
  }

  const Detection* Find(const DetectResult& r) { return FindObject(r, id_); }

  static const Detection* FindObject(const DetectResult& r, int64_t object_id) {
    for (const Detection& d : r.detections) {
      if (d.object_id == object_id) return &d;
    }
    return nullptr;
  }

  // The poster's left four fifths ("large") and the strip at its right ("strip": fewer
  // keypoints, so a lower confidence), taught into an engine with `options` on camera "desk"
  // (a teach seeds its track on its own camera). Init must have run (for teach_).
  struct TwoParts {
    std::unique_ptr<Reacquirer> engine;  // null when it could not be made (with a failure)
    int64_t large = 0, strip = 0;
    double cut_x = 0.0;  // where the parts meet, teach-image px
  };
  TwoParts TaughtTwoParts(const EngineOptions& options) {
    TwoParts out;
    const cv::Rect2d box = BoundingBox(teach_.gesture_teach);
    out.cut_x = box.x + box.width * 0.8;
    const double cut = out.cut_x;
    const Polygon large{{box.x, box.y}, {cut - 2, box.y}, {cut - 2, box.br().y}, {box.x, box.br().y}};
    const Polygon strip{{cut + 2, box.y}, {box.br().x, box.y}, {box.br().x, box.br().y},
                        {cut + 2, box.br().y}};
    auto engine = Reacquirer::Create(options);
    EXPECT_TRUE(engine.ok()) << engine.status().ToString();
    if (!engine.ok()) return out;
    Frame tf;
    tf.image = teach_.image;
    tf.camera_id = "desk";
    auto large_id = (*engine)->Teach(tf, large, "large");
    auto strip_id = (*engine)->Teach(tf, strip, "strip");
    EXPECT_TRUE(large_id.ok() && strip_id.ok());
    if (!large_id.ok() || !strip_id.ok()) return out;
    out.large = large_id->object_id;
    out.strip = strip_id->object_id;
    out.engine = std::move(engine).value();
    return out;
  }

  MemoryObjectStore store_;
  std::unique_ptr<Reacquirer> engine_;
  testing::TeachFrame teach_;
  int64_t id_ = 0;
};

// A blur that SIFT cannot see through but the track's correlation still can.
constexpr double kHeavyBlur = 5.0;

TEST_F(EngineTrackTest, ReportsTheTrackWhereReacquisitionFailsAndMarksIt) {
  Init(EngineOptions::Defaults());
  // Frame 1: sharp, reacquired (and the track re-seeded from it).
  auto r1 = engine_->Detect(FrameOf(SceneAt(4, 0), 1));
  ASSERT_TRUE(r1.ok());
  const Detection* d1 = Find(*r1);
  ASSERT_NE(d1, nullptr);
  EXPECT_EQ(d1->source, DetectionSource::kReacquired);
  const int64_t seen_ns = engine_->GetSummary(id_)->last_seen->timestamp_ns;

  // Frame 2: heavily blurred. Reacquisition alone finds nothing there (checked on a second
  // engine without tracking), the track does.
  const testing::Scene blurred = SceneAt(8, kHeavyBlur);
  {
    EngineOptions off = EngineOptions::Defaults();
    off.track.enabled = false;
    auto plain = Reacquirer::Create(off);
    ASSERT_TRUE(plain.ok());
    Frame tf;
    tf.image = teach_.image;
    ASSERT_TRUE((*plain)->Teach(tf, teach_.gesture_teach, "poster").ok());
    auto r = (*plain)->Detect(FrameOf(blurred, 2));
    ASSERT_TRUE(r.ok());
    ASSERT_TRUE(r->detections.empty()) << "the blur must defeat reacquisition for this test";
  }
  auto r2 = engine_->Detect(FrameOf(blurred, 2));
  ASSERT_TRUE(r2.ok());
  const Detection* d2 = Find(*r2);
  ASSERT_NE(d2, nullptr) << "the track should carry the object through the blurred frame";
  EXPECT_EQ(d2->source, DetectionSource::kTracked);
  EXPECT_LT(d2->confidence, d1->confidence);
  EXPECT_GT(d2->confidence, 0.0);
  EXPECT_EQ(d2->num_inliers, 0);
  EXPECT_LT(testing::MaxCornerError(d2->polygon, blurred.true_polygon), 6.0)
      << testing::ToString(d2->polygon) << " vs " << testing::ToString(blurred.true_polygon);
  // A tracked result is reported only: no view, no last-seen update.
  EXPECT_TRUE(r2->views_added.empty());
  EXPECT_EQ(engine_->GetSummary(id_)->last_seen->timestamp_ns, seen_ns);
}

// The poster moving right, 6 px a frame from x = 200, into a shadow fixed in the world (gain
// `gain` past x = 420, a soft edge of 40 px), blurred by `blur` (px), with camera noise on top.
testing::Scene ShadowedSceneAt(int frame, double gain, double blur) {
  constexpr double kShadowX = 420.0, kPenumbra = 40.0;
  testing::SceneOptions o;
  o.photometric.blur_sigma = blur;
  o.frame_from_texture = testing::SimilarityAbout(0.4, 0.0, {kTexW / 2.0, kTexH / 2.0},
                                                  {200.0 + 6.0 * frame, 240.0});
  testing::Scene s = testing::MakeScene(Texture(), Gesture(), o);
  for (int x = static_cast<int>(kShadowX); x < s.image.cols; ++x) {
    const double g = 1.0 - (1.0 - gain) * std::min(1.0, (x - kShadowX) / kPenumbra);
    cv::Mat column = s.image.col(x);
    column.convertTo(column, -1, g);
  }
  cv::Mat noise(s.image.size(), CV_16SC(s.image.channels()));
  cv::RNG rng(static_cast<uint64_t>(frame) + 1);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 2.0);
  cv::Mat out;
  s.image.convertTo(out, CV_16S);
  out += noise;
  out.convertTo(s.image, s.image.type());
  return s;
}

// The appearance bridge through the engine: the poster moves into a shadow where the camera's
// exposure lengthens (a blur growing 0.2 px a frame from frame 15, to 4 px). Reacquisition
// verifies it on the first frames, the track carries it on, and from frame 41 only the bridge
// does: every result there is TRACKED and marked bridged; every result is on the poster (IoU >
// 0.7) and a bridged one adds no view. Without the bridge (track_bridge_max_s 0) nothing is
// reported on frames 41-50. The bridge needs ring corners tracked for
// track_bridge_motion_frames while each verification re-seeded the track, so this also shows
// the ring carried through re-seeds (without that, checked by mutation, nothing is bridged).
// (Measured when written: reacquired to frame 31, the appearance test holds to 39; with the
// blur capped at 3.6 or 4.5 px the bridge also lasts to frame 50, at 5 px the blur takes its
// ring corners and it ends at frame 44.)
TEST_F(EngineTrackTest, TheAppearanceBridgeCarriesAnObjectIntoAShadowAndMarksItBridged) {
  Init(EngineOptions::Defaults());  // for teach_
  auto run = [&](double bridge_max_s, int* bridged, int* reported_last_10) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.bridge_max_s = bridge_max_s;
    *bridged = 0;
    *reported_last_10 = 0;
    std::unique_ptr<Reacquirer> engine = TaughtEngine(options);
    ASSERT_NE(engine, nullptr);
    for (int f = 1; f <= 50; ++f) {
      const testing::Scene s = ShadowedSceneAt(f, 0.25, std::clamp((f - 15) * 0.2, 0.0, 4.0));
      auto r = engine->Detect(FrameOf(s, f));
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      const Detection* d = r->detections.empty() ? nullptr : &r->detections[0];
      if (f > 40 && d != nullptr) {
        ++*reported_last_10;
        EXPECT_TRUE(d->bridged) << "frame " << f;
      }
      if (d == nullptr) continue;
      if (f <= 10) {
        EXPECT_EQ(d->source, DetectionSource::kReacquired) << "frame " << f;
      }
      const double iou = BoxIoU(BoundingBox(d->polygon), BoundingBox(s.true_polygon));
      EXPECT_GT(iou, 0.7) << "frame " << f;
      if (d->bridged) {
        ++*bridged;
        EXPECT_EQ(d->source, DetectionSource::kTracked) << "frame " << f;
        EXPECT_LT(d->confidence, 1.0) << "frame " << f;
        EXPECT_TRUE(r->views_added.empty()) << "frame " << f;
      }
    }
  };
  int bridged = 0, last_10 = 0;
  run(EngineOptions::Defaults().track.bridge_max_s, &bridged, &last_10);
  std::cout << "[bridge] bridged frames " << bridged << ", frames 41-50 reported " << last_10
            << "\n";
  EXPECT_GE(bridged, 5);
  EXPECT_EQ(last_10, 10);
  run(0.0, &bridged, &last_10);
  EXPECT_EQ(bridged, 0);
  EXPECT_EQ(last_10, 0) << "without the bridge the object must be lost in the shadow";
}

TEST(EngineStaticSceneTest, NewViewDropsTheSceneAStaticCameraShowedWhileTheObjectWasElsewhere) {
  // A static camera over one cluttered scene. The poster is taught at the left with a gesture
  // that takes in 40 px of the scene around it, verified there on frames 1-3, then seen at the
  // right at 1.3x (a new view). Its region there holds the poster and the scene around it; the
  // frames of the left, with the poster's box apart from that region, show that scene at the
  // same place, so the guard (new_view_static_keyframes) keeps it out of the new view.
  const cv::Mat scene = testing::MakeClutter(800, 600, 3);
  const cv::Point2d texture_centre(kTexW / 2.0, kTexH / 2.0);
  auto frame_at = [&](double scale, const cv::Point2d& at, int index) {
    Frame f;
    f.image = scene.clone();
    testing::RenderPlane(Texture(), testing::SimilarityAbout(scale, 0.0, texture_centre, at),
                         &f.image);
    testing::PhotometricOptions p;
    p.noise_sigma = 1.0;
    testing::ApplyPhotometric(p, 100 + static_cast<uint64_t>(index), &f.image);
    f.timestamp_ns = index * kFrameNs;
    f.camera_id = "front";
    return f;
  };
  const cv::Point2d left(180.0, 300.0), right(560.0, 300.0);
  const Homography right_from_texture = testing::SimilarityAbout(0.4 * 1.3, 0.0, texture_centre,
                                                                 right);
  const double hw = 0.2 * kTexW + 40, hh = 0.2 * kTexH + 40;  // the poster's half size + 40
  const Polygon gesture = {{left.x - hw, left.y - hh},
                           {left.x + hw, left.y - hh},
                           {left.x + hw, left.y + hh},
                           {left.x - hw, left.y + hh}};
  struct Split {
    int poster = 0;  // keypoints of the new view on the poster, clear of its edge
    int scene = 0;   // on the scene around it, clear of the edge
  };
  auto new_view = [&](int keyframes) -> std::optional<Split> {
    EngineOptions options = EngineOptions::Defaults();
    options.augmentation.min_frame_gap = 0;
    options.augmentation.new_view_static_keyframes = keyframes;
    options.augmentation.new_view_static_spacing_s = 0.05;
    auto engine = Reacquirer::Create(options);
    EXPECT_OK(engine);
    if (!engine.ok()) return std::nullopt;
    StatusOr<TeachResult> t = (*engine)->Teach(frame_at(0.4, left, 0), gesture, "poster");
    EXPECT_OK(t);
    if (!t.ok()) return std::nullopt;
    for (int i = 1; i <= 3; ++i) {
      StatusOr<DetectResult> r = (*engine)->Detect(frame_at(0.4, left, i));
      EXPECT_OK(r);
      if (!r.ok() || r->detections.size() != 1u) return std::nullopt;
      EXPECT_TRUE(r->views_added.empty()) << "no scale change at the left";
    }
    StatusOr<DetectResult> r = (*engine)->Detect(frame_at(0.4 * 1.3, right, 4));
    EXPECT_OK(r);
    if (!r.ok() || r->views_added.size() != 1u) return std::nullopt;
    StatusOr<Object> o = (*engine)->GetObject(t->object_id);
    EXPECT_OK(o);
    if (!o.ok() || o->views.size() != 2u) return std::nullopt;
    const Homography texture_from_frame = right_from_texture.inv();
    Split split;
    for (const cv::Point2d& p : o->views[1].points) {
      const cv::Point2d q = Apply(texture_from_frame, p);  // texture px; 1 frame px = 1.9 here
      if (q.x > 20 && q.x < kTexW - 20 && q.y > 20 && q.y < kTexH - 20) ++split.poster;
      if (q.x < -20 || q.x > kTexW + 20 || q.y < -20 || q.y > kTexH + 20) ++split.scene;
    }
    return split;
  };
  const std::optional<Split> off = new_view(0);
  const std::optional<Split> on = new_view(4);
  ASSERT_TRUE(off.has_value()) << "no new view with the guard off";
  ASSERT_TRUE(on.has_value()) << "no new view with the guard on";
  std::cout << "[static scene] off: " << off->poster << " poster / " << off->scene
            << " scene keypoints; on: " << on->poster << " / " << on->scene << "\n";
  EXPECT_GT(off->scene, 30);
  EXPECT_LT(on->scene, off->scene / 4);  // most of it
  EXPECT_GT(on->poster, 0.9 * off->poster);

  EngineOptions bad = EngineOptions::Defaults();
  bad.augmentation.new_view_static_keyframes = kMaxStaticKeyframes + 1;
  EXPECT_THAT(Reacquirer::Create(bad).status(),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("new_view_static_keyframes")));
}

// track_max_cameras: at most that many cameras keep tracks; a new camera past it drops the least
// recently seen camera's, as after a cut there (so a client cycling through camera ids cannot
// make the engine keep a frame and a pyramid per id). The poster is found on "front", then two
// other cameras send a frame each, then "front" sends the blurred frame the track carries: with
// room for 3 cameras it is TRACKED, with room for 2 "front" was dropped and it is not found.
TEST_F(EngineTrackTest, CamerasPastTheCapDropTheLeastRecentlySeenCamerasTracks) {
  Init(EngineOptions::Defaults());  // for teach_
  const testing::Scene blurred = SceneAt(8, kHeavyBlur);
  for (const int cap : {3, 2}) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.max_cameras = cap;
    auto engine = TaughtEngine(options);
    ASSERT_NE(engine, nullptr);
    ASSERT_NE(Find(*engine->Detect(FrameOf(SceneAt(4, 0), 1))), nullptr);
    for (const char* other : {"left", "right"}) {
      Frame f = FrameOf(SceneAt(4, 0), 1);
      f.camera_id = other;
      ASSERT_TRUE(engine->Detect(f).ok());
    }
    auto r = engine->Detect(FrameOf(blurred, 2));
    ASSERT_TRUE(r.ok());
    if (cap == 3) {
      ASSERT_NE(Find(*r), nullptr);
      EXPECT_EQ(Find(*r)->source, DetectionSource::kTracked);
    } else {
      EXPECT_EQ(Find(*r), nullptr) << "camera 'front' kept its tracks past the cap";
    }
  }
  EngineOptions bad = EngineOptions::Defaults();
  bad.track.max_cameras = 0;
  EXPECT_THAT(bad.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("max_cameras")));
}

TEST_F(EngineTrackTest, ACameraKeepsAtMostTrackMaxPerCameraTracksTheMostConfident) {
  Init(EngineOptions::Defaults());  // for teach_
  // Two objects: the poster's left four fifths and the strip at its right (fewer keypoints, so a
  // lower confidence), taught on another camera (a teach seeds its own track there). Both are
  // found on "front"'s sharp frame 1. On frame 2, blurred, the large part is still reacquired
  // but the strip only by its track: with one track per camera it goes to the large part.
  const testing::Scene blurred = SceneAt(8, 3.0);
  for (const int cap : {2, 1}) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.max_per_camera = cap;
    const TwoParts parts = TaughtTwoParts(options);
    ASSERT_NE(parts.engine, nullptr);
    Reacquirer* engine = parts.engine.get();
    auto r1 = engine->Detect(FrameOf(SceneAt(4, 0), 1));
    ASSERT_TRUE(r1.ok());
    const Detection* l1 = FindObject(*r1, parts.large);
    const Detection* s1 = FindObject(*r1, parts.strip);
    ASSERT_TRUE(l1 && s1) << "both parts must be found on the sharp frame for this test";
    ASSERT_GT(l1->confidence, s1->confidence) << "the strip must be the less confident";
    auto r2 = engine->Detect(FrameOf(blurred, 2));
    ASSERT_TRUE(r2.ok());
    const Detection* s2 = FindObject(*r2, parts.strip);
    if (cap == 2) {
      ASSERT_NE(s2, nullptr) << "the strip's track should carry it through the blur";
      EXPECT_EQ(s2->source, DetectionSource::kTracked) << "the blur must defeat its reacquisition";
    } else {
      EXPECT_EQ(s2, nullptr) << "at track_max_per_camera 1 the strip, less confident, has no track";
    }
  }
  EngineOptions bad = EngineOptions::Defaults();
  bad.track.max_per_camera = 0;
  EXPECT_THAT(bad.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("max_per_camera")));
}

TEST_F(EngineTrackTest, AMoreConfidentSeedReplacesATrackWhoseConfidenceDecayed) {
  // track_max_per_camera 1, the two parts of the previous test. Frame 1, sharp: the large part
  // (confidence 1) takes the one track. Frames 2-15: the large part is blurred, so only its
  // track reports it, at a confidence halving every second; the strip stays sharp and verified
  // (about 0.9). Once the large part's track has decayed below that, the strip's seed replaces
  // it: on frame 16, the strip blurred too, the strip is tracked and the large part is not found.
  Init(EngineOptions::Defaults());  // for teach_
  EngineOptions options = EngineOptions::Defaults();
  options.track.max_per_camera = 1;
  const TwoParts parts = TaughtTwoParts(options);
  ASSERT_NE(parts.engine, nullptr);
  Reacquirer* engine = parts.engine.get();
  const double cut = parts.cut_x;
  const int64_t large_id = parts.large, strip_id = parts.strip;
  const testing::Scene sharp = SceneAt(4, 0);
  // The large part blurred up to the cut (in the frame the poster sits 4 px right of the teach),
  // the strip sharp.
  cv::Mat half = sharp.image.clone();
  const cv::Rect left(0, 0, static_cast<int>(cut), half.rows);
  cv::GaussianBlur(half(left), half(left), cv::Size(0, 0), kHeavyBlur);
  auto r1 = engine->Detect(FrameOf(sharp, 1));
  ASSERT_TRUE(r1.ok());
  ASSERT_TRUE(FindObject(*r1, large_id) && FindObject(*r1, strip_id));
  ASSERT_GT(FindObject(*r1, large_id)->confidence, FindObject(*r1, strip_id)->confidence);
  bool large_tracked = false;
  for (int i = 2; i <= 15; ++i) {
    testing::Scene s = sharp;
    s.image = half;
    auto r = engine->Detect(FrameOf(s, i));
    ASSERT_TRUE(r.ok());
    const Detection* l = FindObject(*r, large_id);
    if (i == 2) {
      ASSERT_NE(l, nullptr) << "the large part's track should carry it on frame 2";
      EXPECT_EQ(l->source, DetectionSource::kTracked);
      large_tracked = true;
    }
    ASSERT_NE(FindObject(*r, strip_id), nullptr) << "the sharp strip, frame " << i;
  }
  ASSERT_TRUE(large_tracked);
  // Frame 16: the large part as before, the strip blurred too (3 px: only its track finds it).
  testing::Scene last = sharp;
  last.image = half.clone();
  const cv::Rect right(left.width, 0, last.image.cols - left.width, last.image.rows);
  cv::GaussianBlur(last.image(right), last.image(right), cv::Size(0, 0), 3.0);
  auto r16 = engine->Detect(FrameOf(last, 16));
  ASSERT_TRUE(r16.ok());
  const Detection* s16 = FindObject(*r16, strip_id);
  ASSERT_NE(s16, nullptr) << "the strip's seed should have replaced the decayed track";
  EXPECT_EQ(s16->source, DetectionSource::kTracked);
  EXPECT_EQ(FindObject(*r16, large_id), nullptr);
}

TEST_F(EngineTrackTest, ACamerasTracksHoldAtMostTwoFramesTheOldestEnd) {
  // Each Teach seeds its track on its frame. Three strips of the poster taught on camera
  // "front": on three frames (1 ms apart) the camera keeps the tracks of the two newest frames
  // only (docs/MEMORY.md), so on the next, blurred frame the strip taught first, which only its
  // track can find, is not found, whichever it is; all three taught on one frame are found.
  Init(EngineOptions::Defaults());  // for teach_
  const cv::Rect2d box = BoundingBox(teach_.gesture_teach);
  const auto strip = [&](int k) {
    const double x0 = box.x + box.width * (0.05 + 0.32 * k), x1 = x0 + box.width * 0.2;
    return Polygon{{x0, box.y}, {x1, box.y}, {x1, box.br().y}, {x0, box.br().y}};
  };
  struct Case {
    const char* what;
    std::vector<int64_t> teach_ms;  // of strips 0, 1, 2
    int ended;                      // the strip whose track ends (-1: none)
  };
  for (const Case& c : {Case{"strip 0 on the oldest frame", {0, 1, 2}, 0},
                        Case{"strip 0 on the newest frame", {2, 1, 0}, 2},
                        Case{"all on one frame", {0, 0, 0}, -1}}) {
    SCOPED_TRACE(c.what);
    auto engine = Reacquirer::Create(EngineOptions::Defaults());
    ASSERT_TRUE(engine.ok());
    std::vector<int64_t> ids(3);
    std::vector<int> order{0, 1, 2};
    std::sort(order.begin(), order.end(), [&](int a, int b) { return c.teach_ms[a] < c.teach_ms[b]; });
    for (const int k : order) {  // in time order
      Frame tf;
      tf.image = teach_.image.clone();
      tf.timestamp_ns = c.teach_ms[k] * 1'000'000;
      tf.camera_id = "front";
      auto taught = (*engine)->Teach(tf, strip(k), "strip" + std::to_string(k));
      ASSERT_TRUE(taught.ok()) << taught.status().ToString();
      ids[k] = taught->object_id;
    }
    auto r = (*engine)->Detect(FrameOf(SceneAt(3, 3.0), 1));
    ASSERT_TRUE(r.ok());
    std::map<int64_t, const Detection*> found;
    for (const Detection& d : r->detections) found[d.object_id] = &d;
    for (int k = 0; k < 3; ++k) {
      if (k == c.ended) {
        EXPECT_EQ(found.count(ids[k]), 0u) << "strip " << k << " was taught on the oldest frame";
        continue;
      }
      ASSERT_EQ(found.count(ids[k]), 1u) << "strip " << k;
      EXPECT_EQ(found[ids[k]]->source, DetectionSource::kTracked) << "strip " << k;
    }
  }
}

TEST_F(EngineTrackTest, ACutInTimeEndsTheTrack) {
  Init(EngineOptions::Defaults());
  ASSERT_NE(Find(*engine_->Detect(FrameOf(SceneAt(4, 0), 1))), nullptr);
  // The next frame of the camera comes 2 s later: no longer "closely in time".
  auto r = engine_->Detect(FrameOf(SceneAt(8, kHeavyBlur), 61));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(Find(*r), nullptr);
}

// Issue 30: the robot's rate. Frames 0.1 to 1 s apart, steadily and irregularly, the poster
// moving at 24 px/s and every second frame blurred past reacquisition: the track
// carries each blurred frame (a step of 1 s is within track_max_step_s; at 0.25 s, the limit
// before issue 30, none of these steps but the first would be tracked).
TEST_F(EngineTrackTest, TheTrackCarriesFramesUpToOneSecondApart) {
  Init(EngineOptions::Defaults());
  const std::vector<double> gaps_s = {0.1, 0.33, 0.5, 1.0, 0.7, 0.2, 1.0};
  double t_s = 0.0;
  double dx = 0.0;
  int tracked = 0;
  for (size_t k = 0; k < gaps_s.size(); ++k) {
    t_s += gaps_s[k];
    dx += 24.0 * gaps_s[k];
    const bool blurred = k % 2 == 1;
    const testing::Scene s = SceneAt(dx, blurred ? kHeavyBlur : 0.0);
    Frame f = FrameOf(s, 0);
    f.timestamp_ns = static_cast<int64_t>(std::llround(t_s * 1e9));
    auto r = engine_->Detect(f);
    ASSERT_TRUE(r.ok());
    const Detection* d = Find(*r);
    std::string ends;
    for (const TrackEnd& e : r->tracks_ended) ends += " " + e.check + ": " + e.reason;
    ASSERT_NE(d, nullptr) << "frame " << k << " at " << t_s << " s (" << gaps_s[k]
                          << " s after the previous), " << (blurred ? "blurred" : "sharp")
                          << "; tracks ended:" << ends;
    EXPECT_LT(testing::MaxCornerError(d->polygon, s.true_polygon), 6.0) << "frame " << k;
    if (blurred) {
      EXPECT_EQ(d->source, DetectionSource::kTracked) << "frame " << k;
      ++tracked;
    }
  }
  EXPECT_EQ(tracked, 3);
}

// Issue 30: a cut that keeps the clock (a recording replayed fast, its frames stamped on
// receipt 33 ms apart): the next frame shows another scene, blurred so that only a track could
// report the poster there. The track's own evidence (its motion and appearance tests) ends it:
// nothing is reported, and the track is lost.
TEST_F(EngineTrackTest, ANewSceneOnTheNextFrameEndsTheTrack) {
  Init(EngineOptions::Defaults());
  ASSERT_NE(Find(*engine_->Detect(FrameOf(SceneAt(4, 0), 1))), nullptr);
  testing::SceneOptions o;
  o.frame_from_texture =
      testing::SimilarityAbout(0.4, 0.3, {kTexW / 2.0, kTexH / 2.0}, {300.0, 250.0});
  o.photometric.noise_sigma = 2.0;
  o.photometric.blur_sigma = kHeavyBlur;
  const testing::Scene other = testing::MakeScene(testing::ObjectTexture(7), Gesture(), o);
  auto r = engine_->Detect(FrameOf(other, 2));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(Find(*r), nullptr) << "the poster's track was carried into another scene";
  ASSERT_TRUE(r->track_states.count(id_));
  EXPECT_EQ(r->track_states.at(id_), TrackState::kLost);
}

// Issue 30: lost, then found again. The poster leaves the view for 2 s (frames of another
// scene, 0.5 s apart), comes back sharp and is reacquired, which starts a new track: the blurred
// frame after it is tracked again.
TEST_F(EngineTrackTest, AnObjectLostThenFoundAgainIsTrackedAgain) {
  Init(EngineOptions::Defaults());
  auto at = [](int step) { return static_cast<int64_t>(step) * 500'000'000; };
  Frame f = FrameOf(SceneAt(4, 0), 0);
  f.timestamp_ns = at(1);
  ASSERT_NE(Find(*engine_->Detect(f)), nullptr);
  testing::SceneOptions o;
  o.frame_from_texture =
      testing::SimilarityAbout(0.4, 0.0, {kTexW / 2.0, kTexH / 2.0}, {320.0, 240.0});
  o.photometric.noise_sigma = 2.0;
  for (int step = 2; step <= 5; ++step) {
    Frame away = FrameOf(testing::MakeScene(testing::ObjectTexture(7), Gesture(), o), 0);
    away.timestamp_ns = at(step);
    auto r = engine_->Detect(away);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(Find(*r), nullptr) << "step " << step << ": the poster is out of view";
  }
  Frame back = FrameOf(SceneAt(40, 0), 0);
  back.timestamp_ns = at(6);
  auto found = engine_->Detect(back);
  ASSERT_TRUE(found.ok());
  const Detection* d = Find(*found);
  ASSERT_NE(d, nullptr) << "the poster is back and sharp";
  EXPECT_EQ(d->source, DetectionSource::kReacquired);
  const testing::Scene blurred = SceneAt(52, kHeavyBlur);
  Frame next = FrameOf(blurred, 0);
  next.timestamp_ns = at(7);
  auto r = engine_->Detect(next);
  ASSERT_TRUE(r.ok());
  const Detection* t = Find(*r);
  ASSERT_NE(t, nullptr) << "the new track should carry the blurred frame";
  EXPECT_EQ(t->source, DetectionSource::kTracked);
  EXPECT_LT(testing::MaxCornerError(t->polygon, blurred.true_polygon), 6.0);
}

// Issue 30: a small object (its teach gesture under 50 px a side) at the robot's rate: taught at
// 1/12 of the texture's size (a 45 x 33 px gesture), then moving 6 px and shrinking 2% every
// 0.4 s, every other frame blurred. The object is reported on every frame, on the truth.
TEST(EngineSmallObjectTest, ASmallObjectIsFollowedAtTheRobotsRate) {
  constexpr double kScale = 1.0 / 12.0;
  testing::TeachFrameOptions t;
  t.scale = kScale;
  const testing::TeachFrame teach = testing::MakeTeachFrame(Texture(), Gesture(), t);
  const cv::Rect2d box = BoundingBox(teach.gesture_teach);
  ASSERT_LT(std::max(box.width, box.height), 50.0);
  auto engine = Reacquirer::Create(EngineOptions::Defaults());
  ASSERT_TRUE(engine.ok()) << engine.status().ToString();
  Frame tf;
  tf.image = teach.image;
  tf.camera_id = "front";
  auto taught = (*engine)->Teach(tf, teach.gesture_teach, "small");
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  int reported = 0;
  constexpr int kFrames = 8;
  for (int k = 1; k <= kFrames; ++k) {
    testing::SceneOptions o;
    o.frame_from_texture = testing::SimilarityAbout(kScale * std::pow(0.98, k), 0.0,
                                                    {kTexW / 2.0, kTexH / 2.0},
                                                    {320.0 + 6.0 * k, 240.0});
    o.photometric.noise_sigma = 2.0;
    o.photometric.blur_sigma = k % 2 == 0 ? 1.5 : 0.0;
    const testing::Scene s = testing::MakeScene(Texture(), Gesture(), o);
    Frame f;
    f.image = s.image;
    f.camera_id = "front";
    f.timestamp_ns = static_cast<int64_t>(k) * 400'000'000;
    auto r = (*engine)->Detect(f);
    ASSERT_TRUE(r.ok());
    const Detection* d = nullptr;
    for (const Detection& x : r->detections) {
      if (x.object_id == taught->object_id) d = &x;
    }
    if (d == nullptr) {
      ADD_FAILURE() << "frame " << k << ": the small object is not reported";
      continue;
    }
    EXPECT_GT(HullIoU(d->polygon, s.true_polygon), 0.6)
        << "frame " << k << ": " << testing::ToString(d->polygon) << " vs "
        << testing::ToString(s.true_polygon);
    ++reported;
  }
  EXPECT_EQ(reported, kFrames);
}

TEST_F(EngineTrackTest, TracksArePerCamera) {
  Init(EngineOptions::Defaults());
  ASSERT_NE(Find(*engine_->Detect(FrameOf(SceneAt(4, 0), 1))), nullptr);
  Frame other = FrameOf(SceneAt(8, kHeavyBlur), 2);
  other.camera_id = "rear";
  auto r = engine_->Detect(other);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(Find(*r), nullptr);
}

TEST_F(EngineTrackTest, ThePaperPresetHasNoTracking) {
  Init(EngineOptions::Paper());
  ASSERT_NE(Find(*engine_->Detect(FrameOf(SceneAt(4, 0), 1))), nullptr);
  auto r = engine_->Detect(FrameOf(SceneAt(8, kHeavyBlur), 2));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(Find(*r), nullptr);
}

TEST_F(EngineTrackTest, TheTrackFromTheTeachCarriesTheNextFrame) {
  Init(EngineOptions::Defaults());
  // The first Detect after the teach: blurred. The teach gesture seeded the track.
  auto r = engine_->Detect(FrameOf(SceneAt(3, kHeavyBlur), 1));
  ASSERT_TRUE(r.ok());
  const Detection* d = Find(*r);
  ASSERT_NE(d, nullptr);
  EXPECT_EQ(d->source, DetectionSource::kTracked);
}

// track_min_seed_inliers / track_min_seed_confidence: a first sight (no track of the object on
// the camera within track_max_gap_s) below the bar is reported but starts no track, so the next,
// blurred frame finds nothing; while the teach's chain is recent (its track alive, or ended less
// than track_max_gap_s ago), the same detection renews it.
TEST_F(EngineTrackTest, AWeakFirstSightStartsNoTrackButRenewsARecentOne) {
  auto tracked_after = [&](const EngineOptions& options, int first_frame) {
    std::unique_ptr<Reacquirer> engine = TaughtEngine(options);
    if (!engine) return false;
    auto r1 = engine->Detect(FrameOf(SceneAt(4, 0), first_frame));
    EXPECT_TRUE(r1.ok() && r1->detections.size() == 1);
    if (!r1.ok() || r1->detections.empty()) return false;
    EXPECT_EQ(r1->detections[0].source, DetectionSource::kReacquired);
    auto r2 = engine->Detect(FrameOf(SceneAt(8, kHeavyBlur), first_frame + 1));
    EXPECT_TRUE(r2.ok());
    return r2.ok() && r2->detections.size() == 1 &&
           r2->detections[0].source == DetectionSource::kTracked;
  };
  Init(EngineOptions::Defaults());  // for teach_
  EngineOptions barred = EngineOptions::Defaults();
  barred.track.min_seed_inliers = 100000;
  EngineOptions open = barred;
  open.track.min_seed_inliers = 0;
  open.track.min_seed_confidence = 0.0;
  // Frame 300 is 10 s after the teach: its track and chain are over.
  EXPECT_TRUE(tracked_after(open, 300));
  EXPECT_FALSE(tracked_after(barred, 300)) << "a first sight below the bar started a track";
  // Frame 1 follows the teach: the detection renews the teach's track whatever its strength.
  EXPECT_TRUE(tracked_after(barred, 1));
  // Frame 30 is 1 s after the teach: the teach's track ended on that frame (more than
  // track_max_step_s since the teach), but its chain is recent, and the detection renews it.
  EXPECT_TRUE(tracked_after(barred, 30));
  barred.track.min_seed_inliers = -1;
  EXPECT_THAT(barred.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("seed_inliers")));
  barred.track.min_seed_inliers = 0;
  barred.track.min_seed_confidence = 1.5;
  EXPECT_THAT(barred.Check(),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("seed_confidence")));
}

// guided_augment_needs_identity: a guided verification confirms the track's geometry, not the
// object's identity, so it adds a view only on a track once verified globally at the drift
// guards. Here the global guards are out of reach (100,000 inliers): an approach that starts
// 10 s after the teach grows the model from guided verifications only without the rule and not
// at all with it; right after the teach (the teach's chain, identity 1) it grows with the rule.
TEST_F(EngineTrackTest, GuidedViewsNeedATrackVerifiedGloballyAtTheDriftGuards) {
  Init(EngineOptions::Defaults());  // for teach_
  auto guided_views = [&](bool needs_identity, int first_frame) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.guided_augment_needs_identity = needs_identity;
    return GuidedViewsOnApproach(options, first_frame);
  };
  EXPECT_GT(guided_views(false, 300), 0) << "the scene must grow the model from guided matches";
  EXPECT_EQ(guided_views(true, 300), 0);
  EXPECT_GT(guided_views(true, 1), 0);
}

// guided_min_frame_gap: views from guided verifications at least that many frames apart (frames
// of the camera, or the time since in frames of 30 fps when that is more). The approach above,
// from the frame after the teach, grows the model by 2 guided views in its 12 frames with no
// gap, and by none at the default 30 (counted from the teach: 0.4 s, 12 frames).
TEST_F(EngineTrackTest, GuidedViewsAreAtLeastGuidedMinFrameGapFramesApart) {
  Init(EngineOptions::Defaults());  // for teach_
  auto guided_views = [&](int gap) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.guided_augment_needs_identity = false;
    return GuidedViewsOnApproach(options, 1, 0.0, gap);
  };
  // Measured at the default itself, whatever it is (a default below 12 frames fails here).
  const int gap = EngineOptions::Defaults().track.guided_min_frame_gap;
  const int none = guided_views(0), at_default = guided_views(gap);
  std::cout << "[guided gap] views in 12 frames: gap 0 " << none << ", gap " << gap << " "
            << at_default << "\n";
  EXPECT_GE(none, 2);
  EXPECT_EQ(at_default, 0);
}

// guided_augment_min_track_scale: a guided view needs the track's own motion to have changed the
// object's scale by that factor since its last view. The approach above grows the object 1.38x
// over its 12 frames as the track sees it: views at no bar and at the default 1.05, none at 2.
TEST_F(EngineTrackTest, GuidedViewsNeedTheTracksOwnScaleChange) {
  Init(EngineOptions::Defaults());  // for teach_
  auto guided_views = [&](double bar) {
    EngineOptions options = EngineOptions::Defaults();
    options.track.guided_augment_needs_identity = false;
    options.track.guided_augment_min_track_scale = bar;
    return GuidedViewsOnApproach(options, 300);
  };
  // Measured at the default itself: a default the 1.38x approach cannot pass fails here.
  const double bar = EngineOptions::Defaults().track.guided_augment_min_track_scale;
  ASSERT_GT(bar, 1.0);  // off (0) would not be the guard this test is about
  const int none = guided_views(0.0), at_default = guided_views(bar), at_two = guided_views(2.0);
  std::cout << "[track scale] guided views in 12 frames: bar 0 " << none << ", " << bar << " "
            << at_default << ", 2 " << at_two << "\n";
  EXPECT_GT(none, 0);
  EXPECT_GT(at_default, 0);
  EXPECT_EQ(at_two, 0);
  EngineOptions bad = EngineOptions::Defaults();
  bad.track.guided_augment_min_track_scale = 0.9;
  EXPECT_THAT(bad.Check(),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("guided_augment_min_track_scale")));
}

// The weak-evidence tests are applied to the engine's hypotheses: with weak_confidence above
// any confidence and every correspondence required to be an inlier (a noisy frame always has a
// few outliers among its correspondences), the object is no longer found; with the defaults it
// is. (The confidence is the plain share of the view's keypoints here, so that it is below 1.)
TEST_F(EngineTrackTest, WeakEvidenceTestsApplyToTheEnginesHypotheses) {
  Init(EngineOptions::Defaults());  // for teach_
  auto found = [&](const EngineOptions& options) {
    EngineOptions o = options;
    o.track.enabled = false;
    o.confidence.max_view_size = 0;  // the confidence is the share of the view's keypoints, < 1
    std::unique_ptr<Reacquirer> engine = TaughtEngine(o);
    if (!engine) return false;
    auto r = engine->Detect(FrameOf(SceneAt(6, 1.0), 1));
    EXPECT_TRUE(r.ok());
    if (r.ok() && !r->detections.empty()) {
      const Detection& d = r->detections[0];
      EXPECT_LT(d.num_inliers, d.num_matches) << "the scene must leave some outliers";
      EXPECT_LT(d.confidence, 1.0);
      EXPECT_GE(d.anisotropy, 1.0);
      EXPECT_LT(d.anisotropy, 1.1) << "a similarity";
    }
    return r.ok() && !r->detections.empty();
  };
  EXPECT_TRUE(found(EngineOptions::Defaults()));
  EngineOptions strict = EngineOptions::Defaults();
  strict.reasoning.weak_confidence = 1.0;
  strict.reasoning.weak_min_inlier_ratio = 1.0;
  EXPECT_FALSE(found(strict));
}

TEST(EngineTrackableOnlyTest, AGesturePoorInKeypointsIsTaughtTrackableOnly) {
  testing::TeachFrameOptions t;
  t.scale = 0.4;
  const testing::TeachFrame teach = testing::MakeTeachFrame(Texture(), Gesture(), t);
  Frame f;
  f.image = teach.image;
  f.camera_id = "front";
  // A model bar no gesture here can reach: the gesture is "too poor" for a model.
  EngineOptions options = EngineOptions::Defaults();
  options.min_model_keypoints = 100000;
  {
    EngineOptions off = options;
    off.track.enabled = false;
    auto engine = Reacquirer::Create(off);
    ASSERT_TRUE(engine.ok());
    EXPECT_THAT((*engine)->Teach(f, teach.gesture_teach, "poster").status(),
                StatusIs(StatusCode::kFailedPrecondition, HasSubstr("keypoint")));
  }
  auto engine = Reacquirer::Create(options);
  ASSERT_TRUE(engine.ok());
  auto taught = (*engine)->Teach(f, teach.gesture_teach, "poster");
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  EXPECT_TRUE(taught->trackable_only);
  EXPECT_TRUE((*engine)->GetSummary(taught->object_id)->trackable_only);
  // It is followed on the next frame of its camera, and only tracked.
  Frame next;
  next.image = SceneAt(4, 0).image;
  next.timestamp_ns = kFrameNs;
  next.camera_id = "front";
  auto r = (*engine)->Detect(next);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_EQ(r->detections[0].source, DetectionSource::kTracked);
  // A flat region has nothing to track either: refused, saying so.
  Frame flat;
  flat.image = testing::MakeFlatImage(640, 480);
  EXPECT_THAT((*engine)->Teach(flat, teach.gesture_teach, "wall").status(),
              StatusIs(StatusCode::kFailedPrecondition, HasSubstr("corner")));
}

}  // namespace
}  // namespace reacq
