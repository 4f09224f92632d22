// core/engine: Teach then Detect through the one entry point, on seeded synthetic scenes with a
// known homography. Geometry is asserted as the corner error (px) of the reconstituted gesture;
// plus every bad input with its specific code and message, determinism, persistence through a
// store, object management and thread safety.
#include "core/engine/reacquirer.h"

#include <atomic>
#include <cmath>
#include <cstring>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "core/features/features.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::HasSubstrNoCase;
using ::reacq::testing::MaxCornerError;
using ::reacq::testing::MeanCornerError;
using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr int kTexW = testing::kObjectTextureWidth;
constexpr int kTexH = testing::kObjectTextureHeight;
constexpr double kTeachScale = 0.4;  // texture -> teach frame: a 240x180 px object
const cv::Point2d kTexCentre(kTexW / 2.0, kTexH / 2.0);

// Corner-error budget of the reconstituted gesture, px ("below a few px").
constexpr double kMaxCornerErrorPx = 3.0;
constexpr double kMeanCornerErrorPx = 2.0;

const cv::Mat& Texture() { return testing::ObjectTexture(1); }
const cv::Mat& OtherTexture() { return testing::ObjectTexture(2); }
const Polygon& Gesture() { return testing::ObjectGesture(); }
const testing::TeachFrame& Teach() {
  static const testing::TeachFrame tf = [] {
    testing::TeachFrameOptions o;
    o.scale = kTeachScale;
    o.photometric.noise_sigma = 2.0;
    return testing::MakeTeachFrame(Texture(), Gesture(), o);
  }();
  return tf;
}

Frame MakeFrame(const cv::Mat& image, int64_t t_ns = 0) {
  Frame f;
  f.image = image;
  f.timestamp_ns = t_ns;
  return f;
}

std::unique_ptr<Reacquirer> NewEngine(EngineOptions options = EngineOptions::Defaults(),
                                      ObjectStore* store = nullptr) {
  StatusOr<std::unique_ptr<Reacquirer>> e = Reacquirer::Create(options, store);
  EXPECT_OK(e);
  return e.ok() ? std::move(e).value() : nullptr;
}

// Teaches the default object; returns its id.
int64_t TeachDefault(Reacquirer* engine, const std::string& name = "tire pallet") {
  StatusOr<TeachResult> r = engine->Teach(MakeFrame(Teach().image), Teach().gesture_teach, name);
  EXPECT_OK(r);
  return r.ok() ? r->object_id : -1;
}

// The object at `scale` (relative to the teach view) and `rotation_deg`, centred near `centre`.
testing::SceneOptions ObjectAt(double scale, double rotation_deg,
                               cv::Point2d centre = {330, 235}) {
  testing::SceneOptions o;
  o.frame_from_texture =
      testing::SimilarityAbout(kTeachScale * scale, rotation_deg, kTexCentre, centre);
  o.photometric.noise_sigma = 2.0;
  return o;
}

bool BitIdentical(const Homography& a, const Homography& b) {
  return std::memcmp(a.val, b.val, sizeof(a.val)) == 0;
}

// ---- Teach / Detect geometry.

TEST(EngineTest, TeachReportsTheModel) {
  auto engine = NewEngine();
  StatusOr<TeachResult> r =
      engine->Teach(MakeFrame(Teach().image, 123), Teach().gesture_teach, "tire pallet");
  ASSERT_OK(r);
  EXPECT_EQ(r->name, "tire pallet");
  EXPECT_EQ(r->num_views, 1);
  EXPECT_GT(r->num_keypoints, 100);
  // The model is the keypoints inside the gesture.
  StatusOr<FeatureSet> f = ExtractFeatures(Teach().image, engine->options().features);
  ASSERT_OK(f);
  EXPECT_EQ(r->num_keypoints, static_cast<int>(KeypointsInPolygon(*f, Teach().gesture_teach).size()));
  StatusOr<Object> o = engine->GetObject(r->object_id);
  ASSERT_OK(o);
  ASSERT_EQ(o->views.size(), 1u);
  const View& v = o->views[0];
  EXPECT_TRUE(v.from_user);
  EXPECT_EQ(v.timestamp_ns, 123);
  EXPECT_EQ(v.camera_id, "default");
  EXPECT_EQ(v.gesture, Teach().gesture_teach);
  EXPECT_EQ(v.num_keypoints(), r->num_keypoints);
  EXPECT_EQ(v.descriptors.rows, r->num_keypoints);
  EXPECT_EQ(v.image_width, 640);
  EXPECT_EQ(v.image_height, 480);
  EXPECT_FALSE(v.robot_pose.has_value());
  for (const auto& p : v.points) EXPECT_TRUE(PointInPolygon(v.gesture, p));
  EXPECT_EQ(engine->num_objects(), 1);
  EXPECT_EQ(engine->num_views(), 1);
}

TEST(EngineTest, DetectOnTheTeachFrameReturnsTheGesture) {
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(Teach().image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  const Detection& d = r->detections[0];
  EXPECT_EQ(d.object_id, id);
  EXPECT_EQ(d.name, "tire pallet");
  EXPECT_LT(MaxCornerError(d.polygon, Teach().gesture_teach), 0.5);
  EXPECT_GT(d.confidence, 0.8);
  EXPECT_GT(r->num_frame_features, 500);
  EXPECT_TRUE(r->views_added.empty());  // no scale change: no new view
}

struct SweepCase {
  double scale;
  double rotation_deg;
};

class EngineSweepTest : public ::testing::TestWithParam<SweepCase> {};

TEST_P(EngineSweepTest, ReconstitutedGestureWithinAFewPixels) {
  const SweepCase& c = GetParam();
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  const testing::Scene scene =
      testing::MakeScene(Texture(), Gesture(), ObjectAt(c.scale, c.rotation_deg));
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u) << "scale " << c.scale << " rotation " << c.rotation_deg;
  const Detection& d = r->detections[0];
  EXPECT_EQ(d.object_id, id);
  const double mean = MeanCornerError(d.polygon, scene.true_polygon);
  const double max = MaxCornerError(d.polygon, scene.true_polygon);
  std::cout << "[sweep] scale " << c.scale << "x rotation " << c.rotation_deg
            << " deg: mean corner error " << mean << " px, max " << max << " px, confidence "
            << d.confidence << ", inliers " << d.num_inliers << "\n";
  EXPECT_LT(mean, kMeanCornerErrorPx) << testing::ToString(d.polygon) << " vs "
                                      << testing::ToString(scene.true_polygon);
  EXPECT_LT(max, kMaxCornerErrorPx);
  // frame_from_teach maps the teach gesture onto the reported polygon.
  EXPECT_LT(MaxCornerError(Apply(d.frame_from_teach, Teach().gesture_teach), d.polygon), 1e-6);
}

std::vector<SweepCase> SweepCases() {
  std::vector<SweepCase> cases;
  for (double s : {0.4, 0.6, 1.0, 1.6, 2.5}) {
    for (double r : {0.0, 30.0, 90.0, 180.0}) cases.push_back({s, r});
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(ScaleAndRotation, EngineSweepTest, ::testing::ValuesIn(SweepCases()),
                         [](const ::testing::TestParamInfo<SweepCase>& param_info) {
                           return "scale" + std::to_string(static_cast<int>(param_info.param.scale * 100)) +
                                  "pct_rot" + std::to_string(static_cast<int>(param_info.param.rotation_deg));
                         });

TEST(EngineTest, ConfidenceIsAProportionAtMostOne) {
  // ALGORITHM.md step 5: c = (inliers / |v|) * min(alpha * inliers, 1), a share of the view's
  // features, so 0 <= c <= 1 (t_c, t_c_match and the high-confidence bar are read on that scale).
  auto engine = NewEngine();
  TeachDefault(engine.get());
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(Teach().image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_GE(r->detections[0].confidence, 0.0);
  EXPECT_LE(r->detections[0].confidence, 1.0)
      << r->detections[0].num_inliers << " inliers of a " << engine->ListObjects()[0].num_keypoints
      << "-keypoint view";
}

TEST(EngineTest, MinDistinctInliersIsABarOnTheVerifiedHypothesis) {
  // min_distinct_inliers refuses a hypothesis whose inliers are at fewer distinct locations than
  // the bar (a chance fit of a crowded database puts 8-21 inliers on 4-6 frame keypoints). A
  // synthetic scene cannot stage that collapse reliably: this checks that the bar is applied to
  // every verified hypothesis and that the default keeps a true detection. Which locations count
  // as one is CountDistinctPointsTest's.
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(0.8, 20));
  auto engine = NewEngine();
  TeachDefault(engine.get());
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  const int inliers = r->detections[0].num_inliers;
  ASSERT_GT(inliers, EngineOptions::Defaults().min_distinct_inliers);

  EngineOptions barred = EngineOptions::Defaults();
  barred.min_inliers = 0;
  barred.min_distinct_inliers = inliers + 1;  // more distinct inliers than there are inliers
  barred.track.enabled = false;
  auto strict = NewEngine(barred);
  TeachDefault(strict.get());
  r = strict->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  EXPECT_TRUE(r->detections.empty()) << r->detections[0].num_inliers << " inliers";

  barred.min_distinct_inliers = 0;  // off: the same engine finds it
  auto off = NewEngine(barred);
  TeachDefault(off.get());
  r = off->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  EXPECT_EQ(r->detections.size(), 1u);
}

TEST(EngineTest, PerspectiveTiltIsRecovered) {
  auto engine = NewEngine();
  TeachDefault(engine.get());
  testing::SceneOptions o = ObjectAt(1.2, 15);
  o.frame_from_texture =
      testing::TiltAbout(35, 15, 700, {330, 235}) * o.frame_from_texture;
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
}

TEST(EngineTest, PhotometricChangesAreTolerated) {
  auto engine = NewEngine();
  TeachDefault(engine.get());
  testing::SceneOptions o = ObjectAt(0.9, -20);
  o.photometric.blur_sigma = 1.0;
  o.photometric.contrast = 0.7;
  o.photometric.brightness = 45;
  o.photometric.noise_sigma = 5;
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
}

TEST(EngineTest, GreyFramesWork) {
  auto engine = NewEngine();
  cv::Mat grey_teach, grey_scene;
  cv::cvtColor(Teach().image, grey_teach, cv::COLOR_BGR2GRAY);
  ASSERT_OK(engine->Teach(MakeFrame(grey_teach), Teach().gesture_teach, "grey"));
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.3, 45));
  cv::cvtColor(scene.image, grey_scene, cv::COLOR_BGR2GRAY);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(grey_scene));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
}

TEST(EngineTest, AbsentObjectIsNotDetected) {
  auto engine = NewEngine();
  TeachDefault(engine.get());
  // Clutter only: a normal empty result, not an error.
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(testing::MakeClutter(640, 480, 4242)));
  ASSERT_OK(r);
  EXPECT_TRUE(r->detections.empty());
  // A different object (another texture) where the object would be.
  const testing::Scene other = testing::MakeScene(OtherTexture(), Gesture(), ObjectAt(1.0, 0));
  r = engine->Detect(MakeFrame(other.image));
  ASSERT_OK(r);
  EXPECT_TRUE(r->detections.empty());
}

TEST(EngineTest, DifferentTextureDistractorDoesNotDisturb) {
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  testing::SceneOptions o = ObjectAt(0.8, 10, {190, 240});
  o.distractors.push_back(
      {OtherTexture(), testing::SimilarityAbout(kTeachScale * 0.8, -15, kTexCentre, {470, 240})});
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_EQ(r->detections[0].object_id, id);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
}

TEST(EngineTest, LookAlikeDistractorGivesOneDetectionOnTheRightInstance) {
  // Two instances of the same texture: the object close to its teach appearance, and a
  // look-alike elsewhere, smaller, turned and foreshortened. One detection per model per frame,
  // on the instance that matches the model best, never a blend of the two.
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  testing::SceneOptions o = ObjectAt(0.85, 5, {200, 250});
  const Homography lookalike =
      testing::TiltAbout(30, 0, 700, {490, 200}) *
      testing::SimilarityAbout(kTeachScale * 0.6, -50, kTexCentre, {490, 200});
  o.distractors.push_back({Texture(), lookalike});
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  const Detection& d = r->detections[0];
  EXPECT_EQ(d.object_id, id);
  EXPECT_LT(MaxCornerError(d.polygon, scene.true_polygon), kMaxCornerErrorPx)
      << testing::ToString(d.polygon);
  EXPECT_LT(HullIoU(d.polygon, scene.distractor_polygons[0]), 0.05);
}

TEST(EngineTest, LookAlikeAloneIsFoundWhereItIs) {
  // The same texture is the same object as far as appearance goes: alone in the frame, the
  // "look-alike" is what is reported, with its own geometry.
  auto engine = NewEngine();
  TeachDefault(engine.get());
  testing::SceneOptions o = ObjectAt(0.7, -50, {400, 220});
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
}

TEST(EngineTest, TwoObjectsEachOnItsOwnInstance) {
  auto engine = NewEngine();
  const int64_t a = TeachDefault(engine.get(), "first");
  testing::TeachFrameOptions to;
  to.scale = kTeachScale;
  to.clutter_seed = 3003;
  const testing::TeachFrame other = testing::MakeTeachFrame(OtherTexture(), Gesture(), to);
  StatusOr<TeachResult> b = engine->Teach(MakeFrame(other.image), other.gesture_teach, "second");
  ASSERT_OK(b);
  testing::SceneOptions o = ObjectAt(0.75, 20, {180, 250});
  const Homography second_pose =
      testing::SimilarityAbout(kTeachScale * 0.7, -25, kTexCentre, {470, 230});
  o.distractors.push_back({OtherTexture(), second_pose});
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), o);
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 2u);
  for (const Detection& d : r->detections) {
    const Polygon& truth = d.object_id == a ? scene.true_polygon : scene.distractor_polygons[0];
    EXPECT_TRUE(d.object_id == a || d.object_id == b->object_id);
    EXPECT_LT(MaxCornerError(d.polygon, truth), kMaxCornerErrorPx) << d.name;
  }
  EXPECT_NE(r->detections[0].object_id, r->detections[1].object_id);
  EXPECT_GE(r->detections[0].confidence, r->detections[1].confidence);  // by confidence
}

TEST(EngineTest, DistortedCameraGivesPolygonInObservedPixels) {
  // Teach and detect through a wide-angle lens: the gesture is drawn on the observed (distorted)
  // teach frame, and the reported polygon must land on the observed object.
  CameraCalibration cam;
  cam.fx = cam.fy = 480;
  cam.cx = 322;
  cam.cy = 236;
  cam.distortion = {-0.3, 0.11, 0.0007, -0.0004, -0.02};
  testing::SceneOptions teach_options;
  teach_options.frame_from_texture =
      testing::SimilarityAbout(kTeachScale, 0, kTexCentre, {300, 230});
  teach_options.camera = cam;
  teach_options.clutter_seed = 1001;
  const testing::Scene teach = testing::MakeScene(Texture(), Gesture(), teach_options);

  testing::SceneOptions detect_options = ObjectAt(1.4, 25, {360, 250});
  detect_options.camera = cam;
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), detect_options);

  auto engine = NewEngine();
  Frame tf = MakeFrame(teach.image);
  tf.camera_id = "wide";
  tf.calibration = cam;
  ASSERT_OK(engine->Teach(tf, teach.true_polygon, "lens"));
  Frame df = MakeFrame(scene.image);
  df.camera_id = "wide";  // registered by the teach frame
  StatusOr<DetectResult> r = engine->Detect(df);
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  const double err = MaxCornerError(r->detections[0].polygon, scene.true_polygon);
  std::cout << "[distortion] max corner error " << err << " px\n";
  EXPECT_LT(err, kMaxCornerErrorPx);
}

// ---- Bad input: each gets its specific code and a message that says what is wrong.

class EngineBadInputTest : public ::testing::Test {
 protected:
  void SetUp() override { engine_ = NewEngine(); }
  std::unique_ptr<Reacquirer> engine_;
};

TEST_F(EngineBadInputTest, EmptyImage) {
  EXPECT_THAT(engine_->Teach(MakeFrame(cv::Mat()), Teach().gesture_teach, "x"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("empty")));
  EXPECT_THAT(engine_->Detect(MakeFrame(cv::Mat())),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("empty")));
  EXPECT_EQ(engine_->num_objects(), 0);
}

TEST_F(EngineBadInputTest, UndecodableBytes) {
  // The engine takes decoded frames; the server and tools decode with DecodeImage.
  // (The literal is 38 bytes; this used to read 40, past its end: found by ASan.)
  static const char kBytes[] = "\x89PNG\r\n\x1a\n garbage after a PNG signature";
  EXPECT_THAT(DecodeImage(std::string(kBytes, sizeof kBytes - 1)),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("decode")));
}

TEST_F(EngineBadInputTest, PolygonWithFewerThanThreePoints) {
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), {{100, 100}, {300, 300}}, "x"),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("2"), HasSubstr("3"))));
  EXPECT_EQ(engine_->num_objects(), 0);
}

TEST_F(EngineBadInputTest, SelfIntersectingPolygon) {
  EXPECT_THAT(
      engine_->Teach(MakeFrame(Teach().image), {{200, 150}, {440, 330}, {440, 150}, {200, 330}}, "x"),
      StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("self-intersect")));
}

TEST_F(EngineBadInputTest, ZeroAreaPolygon) {
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), {{200, 200}, {300, 250}, {400, 300}}, "x"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("area")));
}

TEST_F(EngineBadInputTest, PolygonOutsideTheImage) {
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), {{500, 300}, {700, 300}, {700, 460}, {500, 460}}, "x"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("outside")));
}

TEST_F(EngineBadInputTest, GestureWithTooFewKeypointsSaysHowManyItFound) {
  // A frame that is flat except for one small blob inside the gesture.
  cv::Mat image = testing::MakeFlatImage(640, 480, 120);
  cv::circle(image, {300, 230}, 7, cv::Scalar::all(250), cv::FILLED, cv::LINE_AA);
  const Polygon gesture = {{200, 150}, {440, 150}, {440, 330}, {200, 330}};
  StatusOr<FeatureSet> f = ExtractFeatures(image, engine_->options().features);
  ASSERT_OK(f);
  const int found = static_cast<int>(KeypointsInPolygon(*f, gesture).size());
  ASSERT_GT(found, 0);
  ASSERT_LT(found, engine_->options().min_model_keypoints);
  EXPECT_THAT(engine_->Teach(MakeFrame(image), gesture, "x"),
              StatusIs(StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr(std::to_string(found)),
                             HasSubstr(std::to_string(engine_->options().min_model_keypoints)))));
  // A featureless region: zero found.
  EXPECT_THAT(engine_->Teach(MakeFrame(testing::MakeFlatImage(640, 480)), gesture, "x"),
              StatusIs(StatusCode::kFailedPrecondition, HasSubstr("0 keypoint")));
  EXPECT_EQ(engine_->num_objects(), 0);
}

TEST_F(EngineBadInputTest, DuplicateNameCaseInsensitive) {
  ASSERT_OK(engine_->Teach(MakeFrame(Teach().image), Teach().gesture_teach, "Tire Pallet"));
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), Teach().gesture_teach, "tire pallet"),
              StatusIs(StatusCode::kAlreadyExists, HasSubstr("Tire Pallet")));
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), Teach().gesture_teach, "  Tire Pallet "),
              StatusIs(StatusCode::kAlreadyExists, HasSubstr("already exists")));
  EXPECT_EQ(engine_->num_objects(), 1);
}

TEST_F(EngineBadInputTest, EmptyName) {
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), Teach().gesture_teach, "   "),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("name")));
}

TEST_F(EngineBadInputTest, NaNInAPose) {
  Frame f = MakeFrame(Teach().image);
  f.robot_pose = Pose6D{1, 2, 0, 0, std::numeric_limits<double>::quiet_NaN(), 0};
  EXPECT_THAT(engine_->Teach(f, Teach().gesture_teach, "x"),
              StatusIs(StatusCode::kInvalidArgument,
                       AllOf(HasSubstrNoCase("pose"), HasSubstr("pitch"))));
  EXPECT_THAT(engine_->Detect(f), StatusIs(StatusCode::kInvalidArgument,
                                           AllOf(HasSubstrNoCase("pose"), HasSubstr("pitch"))));
  f.robot_pose = Pose6D{std::numeric_limits<double>::infinity(), 0, 0, 0, 0, 0};
  EXPECT_THAT(engine_->Detect(f), StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("pose")));
  EXPECT_EQ(engine_->num_objects(), 0);
}

TEST_F(EngineBadInputTest, NaNInAGesture) {
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image),
                             {{100, 100}, {std::numeric_limits<double>::quiet_NaN(), 100}, {100, 300}}, "x"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("finite")));
}

TEST_F(EngineBadInputTest, BadCalibration) {
  Frame f = MakeFrame(Teach().image);
  CameraCalibration bad;
  bad.fx = -100;
  bad.fy = 100;
  f.calibration = bad;
  EXPECT_THAT(engine_->Detect(f), StatusIs(StatusCode::kInvalidArgument, HasSubstr("fx")));
  EXPECT_THAT(engine_->RegisterCamera("cam", bad), StatusIs(StatusCode::kInvalidArgument, HasSubstr("fx")));
}

TEST_F(EngineBadInputTest, AddViewToUnknownObject) {
  TeachOptions o;
  o.add_view_to_existing = true;
  EXPECT_THAT(engine_->Teach(MakeFrame(Teach().image), Teach().gesture_teach, "ghost", o),
              StatusIs(StatusCode::kNotFound, HasSubstr("ghost")));
}

TEST_F(EngineBadInputTest, InvalidOptionsRefuseToCreate) {
  EngineOptions o = EngineOptions::Defaults();
  o.ransac.inlier_threshold_px = 0;
  EXPECT_THAT(Reacquirer::Create(o), StatusIs(StatusCode::kInvalidArgument, HasSubstr("t_d")));
}

// ---- Determinism.

TEST(EngineDeterminismTest, SameInputAndSeedGiveBitIdenticalHomographies) {
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.7, 60));
  std::vector<DetectResult> results;
  for (int run = 0; run < 2; ++run) {
    auto engine = NewEngine();
    TeachDefault(engine.get());
    StatusOr<DetectResult> r = engine->Detect(MakeFrame(scene.image));
    ASSERT_OK(r);
    ASSERT_EQ(r->detections.size(), 1u);
    results.push_back(*r);
  }
  const Detection& a = results[0].detections[0];
  const Detection& b = results[1].detections[0];
  EXPECT_TRUE(BitIdentical(a.frame_from_view, b.frame_from_view));
  EXPECT_TRUE(BitIdentical(a.frame_from_teach, b.frame_from_teach));
  EXPECT_EQ(std::memcmp(&a.confidence, &b.confidence, sizeof(double)), 0);
  EXPECT_EQ(a.num_inliers, b.num_inliers);
  ASSERT_EQ(a.polygon.size(), b.polygon.size());
  EXPECT_EQ(std::memcmp(a.polygon.data(), b.polygon.data(), a.polygon.size() * sizeof(cv::Point2d)), 0);
  EXPECT_EQ(results[0].views_added.size(), results[1].views_added.size());
}

TEST(EngineDeterminismTest, RepeatedDetectWithoutAugmentationIsBitIdentical) {
  EngineOptions o = EngineOptions::Defaults();
  o.augmentation.enabled = false;
  auto engine = NewEngine(o);
  TeachDefault(engine.get());
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(0.7, 200));
  StatusOr<DetectResult> a = engine->Detect(MakeFrame(scene.image));
  StatusOr<DetectResult> b = engine->Detect(MakeFrame(scene.image));
  ASSERT_OK(a);
  ASSERT_OK(b);
  ASSERT_EQ(a->detections.size(), 1u);
  ASSERT_EQ(b->detections.size(), 1u);
  EXPECT_TRUE(BitIdentical(a->detections[0].frame_from_view, b->detections[0].frame_from_view));
}

// ---- Object management, persistence.

TEST(EngineObjectsTest, ListQueryRenameRemove) {
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get(), "Tire Pallet");
  std::vector<ObjectSummary> list = engine->ListObjects();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].id, id);
  EXPECT_EQ(list[0].name, "Tire Pallet");
  EXPECT_EQ(list[0].num_views, 1);
  EXPECT_GT(list[0].num_keypoints, 100);

  StatusOr<ObjectSummary> q = engine->QueryByName("Tire Pallet");
  ASSERT_OK(q);
  EXPECT_EQ(q->id, id);
  q = engine->QueryByName("tire pallet");  // case-insensitive
  ASSERT_OK(q);
  EXPECT_EQ(q->id, id);
  EXPECT_THAT(engine->QueryByName("tire palet"),
              StatusIs(StatusCode::kNotFound, AllOf(HasSubstr("tire palet"), HasSubstr("Tire Pallet"))));

  ASSERT_OK(engine->RenameObject(id, "pallet of tires"));
  EXPECT_THAT(engine->QueryByName("Tire Pallet"), StatusIs(StatusCode::kNotFound, ::testing::_));
  ASSERT_OK(engine->QueryByName("pallet of tires"));
  EXPECT_THAT(engine->RenameObject(999, "x"), StatusIs(StatusCode::kNotFound, HasSubstr("999")));

  // Another object cannot take the name.
  testing::TeachFrameOptions to;
  to.scale = kTeachScale;
  const testing::TeachFrame other = testing::MakeTeachFrame(OtherTexture(), Gesture(), to);
  StatusOr<TeachResult> b = engine->Teach(MakeFrame(other.image), other.gesture_teach, "crate");
  ASSERT_OK(b);
  EXPECT_THAT(engine->RenameObject(b->object_id, "Pallet Of Tires"),
              StatusIs(StatusCode::kAlreadyExists, HasSubstr("pallet of tires")));

  ASSERT_OK(engine->RemoveObject(id));
  EXPECT_EQ(engine->num_objects(), 1);
  EXPECT_THAT(engine->GetObject(id), StatusIs(StatusCode::kNotFound, HasSubstr(std::to_string(id))));
  EXPECT_THAT(engine->RemoveObject(id), StatusIs(StatusCode::kNotFound, ::testing::_));
  // The removed object is no longer detected.
  StatusOr<DetectResult> r = engine->Detect(MakeFrame(Teach().image));
  ASSERT_OK(r);
  for (const Detection& d : r->detections) EXPECT_NE(d.object_id, id);
}

TEST(EngineObjectsTest, AddViewToExisting) {
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  testing::TeachFrameOptions to;
  to.scale = kTeachScale * 1.8;
  const testing::TeachFrame near = testing::MakeTeachFrame(Texture(), Gesture(), to);
  TeachOptions o;
  o.add_view_to_existing = true;
  StatusOr<TeachResult> r = engine->Teach(MakeFrame(near.image), near.gesture_teach, "TIRE PALLET", o);
  ASSERT_OK(r);
  EXPECT_EQ(r->object_id, id);
  EXPECT_EQ(r->num_views, 2);
  StatusOr<Object> obj = engine->GetObject(id);
  ASSERT_OK(obj);
  EXPECT_TRUE(obj->views[1].from_user);
}

TEST(EngineObjectsTest, LastSeenAndWorldEstimateFollowDetections) {
  auto engine = NewEngine();
  Frame teach = MakeFrame(Teach().image, 1000);
  teach.robot_pose = Pose6D{1, 2, 0, 0, 0, 0.5};
  StatusOr<TeachResult> t = engine->Teach(teach, Teach().gesture_teach, "pallet");
  ASSERT_OK(t);
  StatusOr<ObjectSummary> s = engine->GetSummary(t->object_id);
  ASSERT_OK(s);
  EXPECT_FALSE(s->last_seen.has_value());
  ASSERT_TRUE(s->world.has_value());
  EXPECT_DOUBLE_EQ(s->world->x_m, 1);
  EXPECT_DOUBLE_EQ(s->world->y_m, 2);

  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.1, 10));
  Frame f = MakeFrame(scene.image, 5000);
  f.robot_pose = Pose6D{3, 4, 0, 0, 0, 1.0};
  StatusOr<DetectResult> r = engine->Detect(f);
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  s = engine->GetSummary(t->object_id);
  ASSERT_OK(s);
  ASSERT_TRUE(s->last_seen.has_value());
  EXPECT_EQ(s->last_seen->timestamp_ns, 5000);
  EXPECT_EQ(s->last_seen->view_id, r->detections[0].view_id);
  EXPECT_LT(MaxCornerError(s->last_seen->polygon, scene.true_polygon), kMaxCornerErrorPx);
  ASSERT_TRUE(s->world.has_value());
  EXPECT_DOUBLE_EQ(s->world->x_m, 3);
  EXPECT_DOUBLE_EQ(s->world->y_m, 4);
}

// A camera's calibration goes to the store when it changes (RegisterCamera, or a frame's), and
// a restarted engine has it. Frames that carry the same calibration again write nothing.
TEST(EngineStoreTest, CameraCalibrationsAreSavedWhenTheyChangeAndSurviveARestart) {
  class CountingStore : public MemoryObjectStore {
   public:
    Status SaveCamera(const std::string& id, const CameraCalibration& c) override {
      ++saves;
      return MemoryObjectStore::SaveCamera(id, c);
    }
    int saves = 0;
  };
  CountingStore store;
  CameraCalibration c;
  c.fx = 500;
  c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  {
    auto engine = NewEngine(EngineOptions::Defaults(), &store);
    ASSERT_OK(engine->RegisterCamera("cam", c));
    EXPECT_EQ(store.saves, 1);
    const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.0, 0));
    for (int i = 0; i < 3; ++i) {
      Frame f = MakeFrame(scene.image, i);
      f.camera_id = "cam";
      f.calibration = c;
      ASSERT_OK(engine->Detect(f));
    }
    EXPECT_EQ(store.saves, 1) << "an unchanged calibration was written again";
    Frame f = MakeFrame(scene.image, 3);
    f.camera_id = "cam";
    c.fx = 520;
    f.calibration = c;
    ASSERT_OK(engine->Detect(f));
    EXPECT_EQ(store.saves, 2);
  }
  auto restarted = NewEngine(EngineOptions::Defaults(), &store);
  const std::optional<CameraCalibration> got = restarted->CameraCalibrationOf("cam");
  ASSERT_TRUE(got.has_value());
  EXPECT_TRUE(SameCalibration(*got, c));
}

TEST(EngineStoreTest, ObjectsAndAddedViewsSurviveARestart) {
  MemoryObjectStore store;
  int64_t id = 0;
  size_t views_after = 0;
  const testing::Scene near = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.6, 0));
  {
    EngineOptions options = EngineOptions::Defaults();
    // A stream of the object at 1.6x from its first frame: its track sees no scale change, and
    // the guided gap (30) would allow no view in 6 frames.
    options.track.guided_min_frame_gap = 0;
    options.track.guided_augment_min_track_scale = 0.0;
    auto engine = NewEngine(options, &store);
    id = TeachDefault(engine.get());
    // Enough frames past the frame-gap floor at a 1.6x scale change: a view is added.
    for (int i = 0; i < 6; ++i) {
      ASSERT_OK(engine->Detect(MakeFrame(near.image, i)));
    }
    StatusOr<Object> o = engine->GetObject(id);
    ASSERT_OK(o);
    views_after = o->views.size();
    EXPECT_GE(views_after, 2u) << "no view added at a 1.6x scale change after 6 frames";
  }
  auto restarted = NewEngine(EngineOptions::Defaults(), &store);
  ASSERT_EQ(restarted->num_objects(), 1);
  StatusOr<Object> o = restarted->GetObject(id);
  ASSERT_OK(o);
  EXPECT_EQ(o->views.size(), views_after);
  EXPECT_EQ(o->name, "tire pallet");
  EXPECT_TRUE(o->last_seen.has_value());
  // The reloaded model still detects, with the same geometry.
  const testing::Scene scene = testing::MakeScene(Texture(), Gesture(), ObjectAt(0.9, 30));
  StatusOr<DetectResult> r = restarted->Detect(MakeFrame(scene.image));
  ASSERT_OK(r);
  ASSERT_EQ(r->detections.size(), 1u);
  EXPECT_LT(MaxCornerError(r->detections[0].polygon, scene.true_polygon), kMaxCornerErrorPx);
  // Ids continue after the stored ones.
  testing::TeachFrameOptions to;
  to.scale = kTeachScale;
  const testing::TeachFrame other = testing::MakeTeachFrame(OtherTexture(), Gesture(), to);
  StatusOr<TeachResult> t = restarted->Teach(MakeFrame(other.image), other.gesture_teach, "crate");
  ASSERT_OK(t);
  EXPECT_GT(t->object_id, id);
}

// A store whose view deletions and replacements fail while `fail` is set (a full disk, a
// locked file).
class FailingReplaceStore : public MemoryObjectStore {
 public:
  Status DeleteView(int64_t object_id, int64_t view_id) override {
    if (fail) return Unavailable("injected: database is locked");
    return MemoryObjectStore::DeleteView(object_id, view_id);
  }
  Status ReplaceView(int64_t object_id, const View& view, int64_t replaced_view_id) override {
    if (fail) return Unavailable("injected: database is locked");
    return MemoryObjectStore::ReplaceView(object_id, view, replaced_view_id);
  }
  bool fail = false;
};

std::vector<int64_t> ViewIds(const Object& o) {
  std::vector<int64_t> ids;
  for (const View& v : o.views) ids.push_back(v.id);
  return ids;
}

// Issue 11: the frame gap before a new view (min_frame_gap, pose unknown) counted every Detect
// of the engine, so on a site where other cameras stream, an object seen again by its own camera
// got a view on its second frame. It now counts the frames of the camera that gave the last view;
// another camera's frames count all.
TEST(EngineAugmentationTest, TheFrameGapCountsTheFramesOfTheCameraThatGaveTheLastView) {
  EngineOptions options = EngineOptions::Defaults();
  options.track.enabled = false;  // each frame a reacquisition: the gap alone decides
  ASSERT_EQ(options.augmentation.min_frame_gap, 5);
  auto engine = NewEngine(options);
  Frame teach = MakeFrame(Teach().image, 1);
  teach.camera_id = "dock";
  ASSERT_OK(engine->Teach(teach, Teach().gesture_teach, "tire pallet"));
  const cv::Mat empty = testing::MakeFlatImage(640, 480);
  for (int i = 0; i < 10; ++i) {  // another camera's traffic
    Frame f = MakeFrame(empty, 2 + i);
    f.camera_id = "aisle";
    ASSERT_OK(engine->Detect(f));
  }
  const testing::Scene near = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.6, 0));
  int first_view_at = -1;  // the dock camera's frame (1-based since the teach) with a new view
  for (int i = 1; i <= 8 && first_view_at < 0; ++i) {
    Frame f = MakeFrame(near.image, 100 + i);
    f.camera_id = "dock";
    StatusOr<DetectResult> r = engine->Detect(f);
    ASSERT_OK(r);
    ASSERT_EQ(r->detections.size(), 1u) << "frame " << i;
    if (!r->views_added.empty()) first_view_at = i;
  }
  EXPECT_EQ(first_view_at, 5);  // 1 with the engine-wide count (11 frames since the teach)
  // Seen by the other camera right after that view: every frame since it counts (the engine's
  // count, as before), so the gap holds there too and passes on the fifth.
  const testing::Scene nearer = testing::MakeScene(Texture(), Gesture(), ObjectAt(2.6, 0));
  int aisle_view_at = -1;
  for (int i = 1; i <= 8 && aisle_view_at < 0; ++i) {
    Frame f = MakeFrame(nearer.image, 200 + i);
    f.camera_id = "aisle";
    StatusOr<DetectResult> r = engine->Detect(f);
    ASSERT_OK(r);
    if (!r->views_added.empty()) aisle_view_at = i;
  }
  EXPECT_EQ(aisle_view_at, 5);
}

// Issue 12: a replacement was InsertView then DeleteView; a failed DeleteView was only logged,
// leaving max_views + 1 views on disk and memory diverged from it.
TEST(EngineStoreTest, AFailedViewReplacementLeavesMemoryAndStoreAlike) {
  FailingReplaceStore store;
  EngineOptions options = EngineOptions::Defaults();
  options.augmentation.max_views = 2;
  // A stream at a constant scale: its track sees no scale change, and the guided gap (30) would
  // allow no view in 6 frames.
  options.track.guided_min_frame_gap = 0;
  options.track.guided_augment_min_track_scale = 0.0;
  auto engine = NewEngine(options, &store);
  const int64_t id = TeachDefault(engine.get());
  auto stored_ids = [&] {
    StatusOr<std::vector<Object>> all = store.LoadAll();
    EXPECT_OK(all);
    return all.ok() && all->size() == 1 ? ViewIds((*all)[0]) : std::vector<int64_t>{};
  };
  const testing::Scene near = testing::MakeScene(Texture(), Gesture(), ObjectAt(1.6, 0));
  for (int i = 0; i < 6; ++i) ASSERT_OK(engine->Detect(MakeFrame(near.image, i)));
  ASSERT_EQ(ViewIds(*engine->GetObject(id)), (std::vector<int64_t>{1, 2}));
  ASSERT_EQ(stored_ids(), (std::vector<int64_t>{1, 2}));
  // Model full; a frame at 0.7x wants a view and must replace view 2, but the store fails.
  const testing::Scene far = testing::MakeScene(Texture(), Gesture(), ObjectAt(0.7, 0));
  store.fail = true;
  int failed_attempts = 0;
  for (int i = 0; i < 12; ++i) {
    StatusOr<DetectResult> r = engine->Detect(MakeFrame(far.image, 100 + i));
    ASSERT_OK(r);
    EXPECT_TRUE(r->views_added.empty()) << "a view reported added although the store failed";
    if (!r->detections.empty()) ++failed_attempts;
    EXPECT_EQ(ViewIds(*engine->GetObject(id)), stored_ids()) << "frame " << i;
  }
  ASSERT_GT(failed_attempts, 5);
  EXPECT_EQ(ViewIds(*engine->GetObject(id)), (std::vector<int64_t>{1, 2}));
  // The store recovers: the replacement happens, in memory and on disk alike.
  store.fail = false;
  bool replaced = false;
  for (int i = 0; i < 12 && !replaced; ++i) {
    StatusOr<DetectResult> r = engine->Detect(MakeFrame(far.image, 200 + i));
    ASSERT_OK(r);
    for (const ViewAdded& a : r->views_added) replaced = replaced || a.replaced_view_id == 2;
  }
  ASSERT_TRUE(replaced);
  const std::vector<int64_t> ids = ViewIds(*engine->GetObject(id));
  EXPECT_EQ(ids.size(), 2u);
  EXPECT_EQ(ids, stored_ids());
  // Ids are never reused: the replacement got a new one.
  EXPECT_GT(ids.back(), 2);
}

// Issue 12: the next object id was max(id) + 1 on load, so deleting the newest object and
// restarting handed its id to the next new object.
TEST(EngineStoreTest, ObjectIdsAreNotReusedAfterDeletingTheNewestAndRestarting) {
  MemoryObjectStore store;
  int64_t deleted = 0;
  {
    auto engine = NewEngine(EngineOptions::Defaults(), &store);
    TeachDefault(engine.get(), "first");
    deleted = TeachDefault(engine.get(), "second");
    ASSERT_OK(engine->RemoveObject(deleted));
  }
  auto restarted = NewEngine(EngineOptions::Defaults(), &store);
  EXPECT_GT(TeachDefault(restarted.get(), "third"), deleted);
}

// ---- Thread safety.

TEST(EngineThreadTest, ConcurrentDetectsAgreeWithSerialResults) {
  // Augmentation off so that the models do not change: every concurrent Detect must give the
  // serial result bit for bit, while other threads teach, list and query.
  EngineOptions o = EngineOptions::Defaults();
  o.augmentation.enabled = false;
  auto engine = NewEngine(o);
  TeachDefault(engine.get());
  std::vector<testing::Scene> scenes;
  for (int i = 0; i < 3; ++i) {
    scenes.push_back(testing::MakeScene(Texture(), Gesture(), ObjectAt(0.8 + 0.3 * i, 40.0 * i)));
  }
  std::vector<Homography> expected;
  for (const auto& s : scenes) {
    StatusOr<DetectResult> r = engine->Detect(MakeFrame(s.image));
    ASSERT_OK(r);
    ASSERT_EQ(r->detections.size(), 1u);
    expected.push_back(r->detections[0].frame_from_view);
  }
  const int64_t first_id = engine->ListObjects()[0].id;
  std::atomic<int> mismatches{0}, failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 3; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 2; ++k) {
        const int i = (t + k) % 3;
        StatusOr<DetectResult> r = engine->Detect(MakeFrame(scenes[i].image));
        if (!r.ok()) {
          ++failures;
          continue;
        }
        bool found = false;
        for (const Detection& d : r->detections) {
          if (d.object_id != first_id) continue;
          found = true;
          if (!BitIdentical(d.frame_from_view, expected[i])) ++mismatches;
        }
        if (!found) ++mismatches;
      }
    });
  }
  threads.emplace_back([&] {
    testing::TeachFrameOptions to;
    to.scale = kTeachScale;
    const testing::TeachFrame other = testing::MakeTeachFrame(OtherTexture(), Gesture(), to);
    if (!engine->Teach(MakeFrame(other.image), other.gesture_teach, "crate").ok()) ++failures;
    for (int k = 0; k < 50; ++k) {
      if (engine->ListObjects().empty()) ++failures;
      if (!engine->QueryByName("tire pallet").ok()) ++failures;
    }
  });
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(mismatches.load(), 0);
  EXPECT_EQ(engine->num_objects(), 2);
}

TEST(EngineThreadTest, ConcurrentDetectsWithAugmentationAndRemoval) {
  // Models grow while threads detect and one object is removed mid-way: no crash, every call
  // returns OK, the models stay consistent.
  auto engine = NewEngine();
  const int64_t id = TeachDefault(engine.get());
  std::vector<testing::Scene> scenes;
  for (int i = 0; i < 3; ++i) {
    scenes.push_back(testing::MakeScene(Texture(), Gesture(), ObjectAt(1.3 + 0.4 * i, 10.0 * i)));
  }
  testing::TeachFrameOptions to;
  to.scale = kTeachScale;
  to.clutter_seed = 77;
  const testing::TeachFrame other = testing::MakeTeachFrame(OtherTexture(), Gesture(), to);
  StatusOr<TeachResult> b = engine->Teach(MakeFrame(other.image), other.gesture_teach, "crate");
  ASSERT_OK(b);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 3; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 3; ++k) {
        if (!engine->Detect(MakeFrame(scenes[(t + k) % 3].image, 10 * t + k)).ok()) ++failures;
      }
    });
  }
  threads.emplace_back([&] {
    if (!engine->RemoveObject(b->object_id).ok()) ++failures;
  });
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(engine->num_objects(), 1);
  StatusOr<Object> o = engine->GetObject(id);
  ASSERT_OK(o);
  EXPECT_GE(o->views.size(), 1u);
  EXPECT_LE(o->views.size(), static_cast<size_t>(engine->options().augmentation.max_views));
  for (size_t i = 0; i < o->views.size(); ++i) {
    EXPECT_EQ(o->views[i].descriptors.rows, o->views[i].num_keypoints());
    if (i > 0) {
      EXPECT_GT(o->views[i].id, o->views[i - 1].id);
    }
  }
  EXPECT_EQ(engine->num_views(), static_cast<int>(o->views.size()));
}

}  // namespace
}  // namespace reacq
