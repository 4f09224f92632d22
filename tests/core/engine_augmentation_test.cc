// Model augmentation through the engine (paper Sec. 3.4, Fig. 7): a synthetic approach whose
// scale grows to 4x the teach view. With augmentation the object is detected in >= 90% of the
// frames and the model grows to several views; with augmentation off (a single view, the paper's
// ablation) the same sequence shows the drop. Both figures are printed to the test log.
#include <cmath>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/engine/reacquirer.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::MeanCornerError;

constexpr int kTexW = 600;
constexpr int kTexH = 450;
constexpr double kTeachScale = 0.22;        // a 132x99 px object in the teach frame, far away
constexpr double kTeachDistanceM = 8.0;     // robot-to-object distance at teach time
// The approach: far frames are blurred (defocus / atmosphere at distance, motion at low
// resolution), close frames sharp; the teach frame is as blurred as the first frame.
constexpr double kBlurFar = 1.5;
constexpr double kBlurNear = 0.3;

struct SequenceResult {
  int frames = 0;
  int detected = 0;          // frames with a correct detection of the object
  int false_detections = 0;  // detections of the object far from the truth
  int views = 0;             // model size at the end
  std::vector<int> detected_at;  // 1 / 0 per frame
  std::vector<double> corner_error_px;  // per frame, NaN when not detected
};

// A detection is correct when its mean corner error is below 5% of the true polygon's size
// (a geometric form of the PASCAL overlap criterion used on the real sequences).
bool Correct(const Polygon& reported, const Polygon& truth) {
  const cv::Rect2d box = BoundingBox(truth);
  return MeanCornerError(reported, truth) < 0.05 * std::hypot(box.width, box.height);
}

class ApproachTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    texture_ = new cv::Mat(testing::MakeTexture(kTexW, kTexH, 11));
    gesture_ = new Polygon(testing::DefaultGesture(kTexW, kTexH));
    testing::TeachFrameOptions o;
    o.scale = kTeachScale;
    o.photometric.noise_sigma = 3.0;
    o.photometric.blur_sigma = kBlurFar;
    teach_ = new testing::TeachFrame(testing::MakeTeachFrame(*texture_, *gesture_, o));
    options_ = new testing::ApproachOptions();
    options_->num_frames = 40;
    options_->end_scale = 4.0;
    options_->blur_sigma_far = kBlurFar;
    options_->blur_sigma_near = kBlurNear;
    plan_ = new std::vector<testing::ApproachStep>(
        testing::PlanApproach(texture_->size(), kTeachScale, *options_));
    frames_ = new std::vector<testing::Scene>();
    for (size_t k = 0; k < plan_->size(); ++k) {
      frames_->push_back(testing::RenderApproachFrame(*texture_, *gesture_, (*plan_)[k],
                                                      static_cast<int>(k), *options_));
    }
  }
  static void TearDownTestSuite() {
    delete texture_;
    delete gesture_;
    delete teach_;
    delete options_;
    delete plan_;
    delete frames_;
  }

  // Robot on a straight line towards the object: the image scale is inversely proportional to
  // the distance.
  static Pose6D PoseAt(double relative_scale) {
    return Pose6D{kTeachDistanceM - kTeachDistanceM / relative_scale, 0, 0, 0, 0, 0};
  }

  static SequenceResult RunSequence(bool augmentation, bool with_poses) {
    EngineOptions o = EngineOptions::Defaults();
    o.augmentation.enabled = augmentation;
    StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(o);
    EXPECT_OK(engine);
    SequenceResult result;
    if (!engine.ok()) return result;
    Frame teach;
    teach.image = teach_->image;
    if (with_poses) teach.robot_pose = PoseAt(1.0);
    StatusOr<TeachResult> t = (*engine)->Teach(teach, teach_->gesture_teach, "object");
    EXPECT_OK(t);
    if (!t.ok()) return result;
    for (size_t k = 0; k < frames_->size(); ++k) {
      Frame f;
      f.image = (*frames_)[k].image;
      f.timestamp_ns = static_cast<int64_t>(k + 1) * 500000000;  // 2 Hz
      if (with_poses) f.robot_pose = PoseAt((*plan_)[k].relative_scale);
      StatusOr<DetectResult> r = (*engine)->Detect(f);
      EXPECT_OK(r);
      ++result.frames;
      bool ok = false;
      double err = std::nan("");
      if (r.ok()) {
        EXPECT_LE(r->detections.size(), 1u);  // one model: at most one detection per frame
        for (const Detection& d : r->detections) {
          err = MeanCornerError(d.polygon, (*frames_)[k].true_polygon);
          if (Correct(d.polygon, (*frames_)[k].true_polygon)) {
            ok = true;
          } else {
            ++result.false_detections;
          }
        }
      }
      result.detected += ok;
      result.detected_at.push_back(ok);
      result.corner_error_px.push_back(err);
    }
    StatusOr<Object> obj = (*engine)->GetObject(t->object_id);
    EXPECT_OK(obj);
    if (obj.ok()) result.views = static_cast<int>(obj->views.size());
    return result;
  }

  static std::string Trace(const SequenceResult& r) {
    std::ostringstream s;
    for (size_t k = 0; k < r.detected_at.size(); ++k) s << (r.detected_at[k] ? '+' : '.');
    return s.str();
  }

  static std::string Errors(const SequenceResult& r) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(1);
    for (size_t k = 0; k < r.corner_error_px.size(); ++k) {
      if (k) s << " ";
      if (std::isnan(r.corner_error_px[k])) {
        s << "-";
      } else {
        s << r.corner_error_px[k];
      }
    }
    return s.str();
  }

  static cv::Mat* texture_;
  static Polygon* gesture_;
  static testing::TeachFrame* teach_;
  static testing::ApproachOptions* options_;
  static std::vector<testing::ApproachStep>* plan_;
  static std::vector<testing::Scene>* frames_;
};

cv::Mat* ApproachTest::texture_ = nullptr;
Polygon* ApproachTest::gesture_ = nullptr;
testing::TeachFrame* ApproachTest::teach_ = nullptr;
testing::ApproachOptions* ApproachTest::options_ = nullptr;
std::vector<testing::ApproachStep>* ApproachTest::plan_ = nullptr;
std::vector<testing::Scene>* ApproachTest::frames_ = nullptr;

TEST_F(ApproachTest, MultiViewKeepsTheObjectWhereASingleViewLosesIt) {
  const SequenceResult multi = RunSequence(/*augmentation=*/true, /*with_poses=*/true);
  const SequenceResult single = RunSequence(/*augmentation=*/false, /*with_poses=*/true);
  const int n = multi.frames;
  ASSERT_EQ(n, 40);
  std::cout << "[augmentation] approach to " << options_->end_scale << "x over " << n
            << " frames (blur " << kBlurFar << " -> " << kBlurNear << " px, noise "
            << options_->noise_sigma << ", poses known)\n"
            << "[augmentation] multi-view: " << multi.detected << "/" << n << " frames, "
            << multi.views << " views; single-view: " << single.detected << "/" << n
            << " frames, " << single.views << " view\n"
            << "[augmentation] multi  " << Trace(multi) << "\n"
            << "[augmentation] single " << Trace(single) << "\n"
            << "[augmentation] multi corner errors px:  " << Errors(multi) << "\n"
            << "[augmentation] single corner errors px: " << Errors(single) << "\n";
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3) << "the model should grow to several views";
  EXPECT_EQ(single.views, 1);
  // The drop: a single view loses the object on a clear share of the approach.
  EXPECT_LE(single.detected, multi.detected - n / 5)
      << "single view does not drop: " << single.detected << "/" << n;
  EXPECT_EQ(multi.false_detections, 0);
}

TEST_F(ApproachTest, ImageOnlySequenceStillGrowsTheModel) {
  // No robot pose: the distance test is skipped and the frame-gap floor paces new views.
  const SequenceResult multi = RunSequence(/*augmentation=*/true, /*with_poses=*/false);
  const int n = multi.frames;
  std::cout << "[augmentation] image-only multi-view: " << multi.detected << "/" << n
            << " frames, " << multi.views << " views\n"
            << "[augmentation] image-only multi " << Trace(multi) << "\n";
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3);
  EXPECT_EQ(multi.false_detections, 0);
}

}  // namespace
}  // namespace reacq
