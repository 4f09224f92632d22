// Model augmentation through the engine (paper Sec. 3.4, Fig. 7): a synthetic approach whose
// scale grows to 4x the teach view. With augmentation the object is detected in >= 90% of the
// frames and the model grows to several views; with augmentation off (a single view, the paper's
// ablation) the same sequence shows the drop. Both figures are printed to the test log.
#include <algorithm>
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
constexpr double kTeachDistanceM = 8.0;  // robot-to-object distance at teach time

// One approach: the object is taught far away (small, and as blurred as the first frame: defocus
// / atmosphere at distance, motion at low resolution); the robot then closes in so that the scale
// grows geometrically to end_scale while the blur fades, with small rotation and translation
// drift and noise.
struct Sequence {
  const char* name;
  double teach_scale;  // texture -> teach frame
  double end_scale;    // relative to the teach view
  double blur_far;
  double blur_near;
  double end_yaw_deg;  // out-of-plane turn of the viewing direction over the approach
};

struct SequenceResult {
  int frames = 0;
  int detected = 0;          // frames with a correct detection of the object
  int false_detections = 0;  // detections of the object far from the truth
  int views = 0;             // model size at the end
  std::vector<int> detected_at;         // 1 / 0 per frame
  std::vector<double> corner_error_px;  // per frame, NaN when not detected
};

// A detection is correct when its mean corner error is below 5% of the true polygon's size
// (a geometric form of the PASCAL overlap criterion used on the real sequences).
bool Correct(const Polygon& reported, const Polygon& truth) {
  const cv::Rect2d box = BoundingBox(truth);
  return MeanCornerError(reported, truth) < 0.05 * std::hypot(box.width, box.height);
}

class Approach {
 public:
  explicit Approach(const Sequence& s) : sequence_(s) {
    texture_ = testing::MakeTexture(kTexW, kTexH, 11);
    gesture_ = testing::DefaultGesture(kTexW, kTexH);
    testing::TeachFrameOptions o;
    o.scale = s.teach_scale;
    o.photometric.noise_sigma = 3.0;
    o.photometric.blur_sigma = s.blur_far;
    teach_ = testing::MakeTeachFrame(texture_, gesture_, o);
    options_.num_frames = 40;
    options_.end_scale = s.end_scale;
    options_.blur_sigma_far = s.blur_far;
    options_.blur_sigma_near = s.blur_near;
    options_.end_yaw_deg = s.end_yaw_deg;
    plan_ = testing::PlanApproach(texture_.size(), s.teach_scale, options_);
    for (size_t k = 0; k < plan_.size(); ++k) {
      frames_.push_back(
          testing::RenderApproachFrame(texture_, gesture_, plan_[k], static_cast<int>(k), options_));
    }
  }

  // Robot on a straight line towards the object: the image scale is inversely proportional to
  // the distance.
  static Pose6D PoseAt(double relative_scale) {
    return Pose6D{kTeachDistanceM - kTeachDistanceM / relative_scale, 0, 0, 0, 0, 0};
  }

  // `tracking` false judges the model alone: at 2 Hz a track now follows the object between
  // reacquisitions (TrackOptions::max_step_s), and its guided verifications hold a single view too.
  SequenceResult Run(bool augmentation, bool with_poses, bool tracking = true) const {
    EngineOptions o = EngineOptions::Defaults();
    o.augmentation.enabled = augmentation;
    o.track.enabled = tracking;
    StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(o);
    EXPECT_OK(engine);
    SequenceResult result;
    if (!engine.ok()) return result;
    Frame teach;
    teach.image = teach_.image;
    if (with_poses) teach.robot_pose = PoseAt(1.0);
    StatusOr<TeachResult> t = (*engine)->Teach(teach, teach_.gesture_teach, "object");
    EXPECT_OK(t);
    if (!t.ok()) return result;
    for (size_t k = 0; k < frames_.size(); ++k) {
      Frame f;
      f.image = frames_[k].image;
      f.timestamp_ns = static_cast<int64_t>(k + 1) * 500000000;  // 2 Hz
      if (with_poses) f.robot_pose = PoseAt(plan_[k].relative_scale);
      StatusOr<DetectResult> r = (*engine)->Detect(f);
      EXPECT_OK(r);
      ++result.frames;
      bool ok = false;
      double err = std::nan("");
      if (r.ok()) {
        EXPECT_LE(r->detections.size(), 1u);  // one model: at most one detection per frame
        for (const Detection& d : r->detections) {
          err = MeanCornerError(d.polygon, frames_[k].true_polygon);
          if (Correct(d.polygon, frames_[k].true_polygon)) {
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

  std::string Describe() const {
    std::ostringstream s;
    s << sequence_.name << ": approach to " << sequence_.end_scale << "x over "
      << options_.num_frames << " frames (blur " << sequence_.blur_far << " -> "
      << sequence_.blur_near << " px, noise " << options_.noise_sigma << ", turn "
      << sequence_.end_yaw_deg << " deg)";
    return s.str();
  }

 private:
  Sequence sequence_;
  cv::Mat texture_;
  Polygon gesture_;
  testing::TeachFrame teach_;
  testing::ApproachOptions options_;
  std::vector<testing::ApproachStep> plan_;
  std::vector<testing::Scene> frames_;
};

std::string Trace(const SequenceResult& r) {
  std::ostringstream s;
  for (int ok : r.detected_at) s << (ok ? '+' : '.');
  return s.str();
}

std::string Errors(const SequenceResult& r) {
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

void Print(const Approach& a, const SequenceResult& multi, const SequenceResult* single) {
  const int n = multi.frames;
  std::cout << "[augmentation] " << a.Describe() << "\n[augmentation] multi-view: "
            << multi.detected << "/" << n << " frames, " << multi.views << " views";
  if (single) {
    std::cout << "; single-view: " << single->detected << "/" << n << " frames, " << single->views
              << " view";
  }
  std::cout << "\n[augmentation]   multi  " << Trace(multi) << "\n";
  if (single) std::cout << "[augmentation]   single " << Trace(*single) << "\n";
  std::cout << "[augmentation]   multi corner errors px:  " << Errors(multi) << "\n";
  if (single) std::cout << "[augmentation]   single corner errors px: " << Errors(*single) << "\n";
}

// The sequence: scale to 4x the teach view, blur at distance, poses known.
// Measured with the product defaults: a single view still holds here on a planar synthetic object
// (39/40); the drop shows on the longer approach below.
TEST(ApproachTest, To4xMultiViewDetectsAtLeastNinetyPercentAndGrows) {
  const Approach a({"4x", 0.22, 4.0, 1.5, 0.3, 0.0});
  const SequenceResult multi = a.Run(/*augmentation=*/true, /*with_poses=*/true);
  const SequenceResult single = a.Run(/*augmentation=*/false, /*with_poses=*/true);
  Print(a, multi, &single);
  const int n = multi.frames;
  ASSERT_EQ(n, 40);
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3) << "the model should grow to several views";
  EXPECT_EQ(single.views, 1);
  EXPECT_GE(multi.detected, single.detected);
  EXPECT_EQ(multi.false_detections, 0);
}

// Longer, to 6x (the object taught smaller and farther): a single view loses the object over the
// last part of the approach while the grown model keeps it. The models alone, without tracks.
TEST(ApproachTest, To6xSingleViewDropsWhereMultiViewHolds) {
  const Approach a({"6x", 0.15, 6.0, 1.5, 0.3, 0.0});
  const SequenceResult multi =
      a.Run(/*augmentation=*/true, /*with_poses=*/true, /*tracking=*/false);
  const SequenceResult single =
      a.Run(/*augmentation=*/false, /*with_poses=*/true, /*tracking=*/false);
  Print(a, multi, &single);
  const int n = multi.frames;
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3);
  EXPECT_EQ(single.views, 1);
  // The drop: a single view misses at least a fifth of the approach more than the model does.
  EXPECT_LE(single.detected, multi.detected - n / 5)
      << "single view does not drop: " << single.detected << "/" << n;
  EXPECT_EQ(multi.false_detections, 0);
}

// 4x while the viewing direction turns by 45 degrees: each new view carries its homography to the
// teach view, so a view added under an inexact model passes its error on to every later view.
TEST(ApproachTest, To4xWithAViewpointTurnDoesNotDrift) {
  const Approach a({"4x+turn", 0.22, 4.0, 1.5, 0.3, 45.0});
  const SequenceResult multi = a.Run(/*augmentation=*/true, /*with_poses=*/true);
  Print(a, multi, nullptr);
  const int n = multi.frames;
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3);
  EXPECT_EQ(multi.false_detections, 0);
  double worst = 0;
  for (double e : multi.corner_error_px) {
    if (!std::isnan(e)) worst = std::max(worst, e);
  }
  EXPECT_LT(worst, 3.0) << "the reconstituted gesture drifts";
}

// No robot pose: the distance test is skipped and the frame-gap floor paces new views.
TEST(ApproachTest, ImageOnlyApproachStillGrowsTheModel) {
  const Approach a({"4x image-only", 0.22, 4.0, 1.5, 0.3, 0.0});
  const SequenceResult multi = a.Run(/*augmentation=*/true, /*with_poses=*/false);
  Print(a, multi, nullptr);
  const int n = multi.frames;
  EXPECT_GE(multi.detected, static_cast<int>(std::ceil(0.9 * n)));
  EXPECT_GE(multi.views, 3);
  EXPECT_EQ(multi.false_detections, 0);
}

}  // namespace
}  // namespace reacq
