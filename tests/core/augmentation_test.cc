// core/augmentation: the unit-level decisions of ALGORITHM.md "Model augmentation": h_min over
// the matching views, d_min over all views, the pose-less frame-gap fallback, the drift guards,
// the view cap and which view is replaced.
#include "core/augmentation/augmentation.h"

#include <cmath>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

const Polygon kGesture = {{100, 100}, {300, 100}, {300, 250}, {100, 250}};

View MakeView(int64_t id, double scale_to_teach, std::optional<Pose6D> pose) {
  View v;
  v.id = id;
  v.from_user = id == 1;
  v.gesture = kGesture;
  v.teach_gesture_undistorted = kGesture;
  v.scale_to_teach = scale_to_teach;
  v.robot_pose = pose;
  return v;
}

Object MakeObject(const std::vector<double>& scales, bool with_poses) {
  Object o;
  o.id = 7;
  o.name = "pallet";
  for (size_t i = 0; i < scales.size(); ++i) {
    std::optional<Pose6D> pose;
    if (with_poses) pose = Pose6D{static_cast<double>(i), 0, 0, 0, 0, 0};  // 1 m apart on x
    o.views.push_back(MakeView(static_cast<int64_t>(i + 1), scales[i], pose));
  }
  o.next_view_id = static_cast<int64_t>(scales.size() + 1);
  return o;
}

// A hypothesis of view `view_index` whose homography scales by `scale` about the gesture centre.
ViewHypothesis Hyp(int view_index, double scale, double confidence = 0.5, int inliers = 60) {
  ViewHypothesis h;
  h.object_id = 7;
  h.view_index = view_index;
  h.view_id = view_index + 1;
  h.frame_from_view = testing::SimilarityAbout(scale, 10, {200, 175}, {320, 240});
  h.confidence = confidence;
  h.num_inliers = inliers;
  h.num_matches = inliers + 10;
  return h;
}

Pose6D At(double x) { return Pose6D{x, 0, 0, 0, 0, 0}; }

TEST(AugmentationDecisionTest, AddsWhenScaleAndDistanceBothExceedTheThresholds) {
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis best = Hyp(0, 1.5);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(2.0), 1, {});
  EXPECT_TRUE(d.add) << d.reason;
  EXPECT_NEAR(d.h_min, 1.5, 1e-9);
  ASSERT_TRUE(d.d_min_m.has_value());
  EXPECT_NEAR(*d.d_min_m, 2.0, 1e-12);
  EXPECT_EQ(d.replace_view_index, -1);
}

TEST(AugmentationDecisionTest, ScaleChangeIsSymmetric) {
  // Moving away (the object shrinks to 1/1.5) is as much a change as approaching.
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis best = Hyp(0, 1.0 / 1.5);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(2.0), 1, {});
  EXPECT_TRUE(d.add) << d.reason;
  EXPECT_NEAR(d.h_min, 1.5, 1e-9);
}

TEST(AugmentationDecisionTest, NoViewWhenTheScaleChangeIsBelowHMin) {
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis best = Hyp(0, 1.15);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(2.0), 10, {});
  EXPECT_FALSE(d.add);
  EXPECT_NEAR(d.h_min, 1.15, 1e-9);
  EXPECT_THAT(d.reason, HasSubstr("h_min"));
}

TEST(AugmentationDecisionTest, HMinIsTheMinimumOverTheMatchingViews) {
  // View 0 sees a 2x change but view 1 already covers this scale (1.1x): no new view.
  const Object o = MakeObject({1.0, 2.0}, true);
  const ViewHypothesis far = Hyp(0, 2.0, 0.3);
  const ViewHypothesis near = Hyp(1, 1.1, 0.6);
  const AugmentationDecision d = DecideAugmentation(o, {far, near}, near, At(5.0), 10, {});
  EXPECT_FALSE(d.add);
  EXPECT_NEAR(d.h_min, 1.1, 1e-9);
  // With only the 2x hypothesis matching, it is added.
  const AugmentationDecision d2 = DecideAugmentation(o, {far}, far, At(5.0), 10, {});
  EXPECT_TRUE(d2.add) << d2.reason;
  EXPECT_NEAR(d2.h_min, 2.0, 1e-9);
}

TEST(AugmentationDecisionTest, NoViewWhenTheRobotHasNotMovedDMin) {
  const Object o = MakeObject({1.0, 1.5}, true);  // views at x = 0 and x = 1
  const ViewHypothesis best = Hyp(0, 2.0);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(1.3), 10, {});
  EXPECT_FALSE(d.add);
  ASSERT_TRUE(d.d_min_m.has_value());
  EXPECT_NEAR(*d.d_min_m, 0.3, 1e-12);  // the minimum over all views, not just the matching
  EXPECT_THAT(d.reason, HasSubstr("d_min"));
  EXPECT_TRUE(DecideAugmentation(o, {best}, best, At(1.6), 10, {}).add);
}

TEST(AugmentationDecisionTest, UnknownPoseSkipsTheDistanceTestButNeedsTheFrameGap) {
  AugmentationOptions opt;
  ASSERT_EQ(opt.min_frame_gap, 5);
  const ViewHypothesis best = Hyp(0, 1.5);
  // Pose unknown now.
  const Object with_poses = MakeObject({1.0}, true);
  AugmentationDecision d = DecideAugmentation(with_poses, {best}, best, std::nullopt, 4, opt);
  EXPECT_FALSE(d.add);
  EXPECT_FALSE(d.d_min_m.has_value());
  d = DecideAugmentation(with_poses, {best}, best, std::nullopt, 5, opt);
  EXPECT_TRUE(d.add) << d.reason;
  EXPECT_FALSE(d.d_min_m.has_value());
  // Pose unknown at a view: same fallback, even though the current pose is known and close.
  const Object without = MakeObject({1.0}, false);
  d = DecideAugmentation(without, {best}, best, At(0.0), 3, opt);
  EXPECT_FALSE(d.add);
  d = DecideAugmentation(without, {best}, best, At(0.0), 6, opt);
  EXPECT_TRUE(d.add) << d.reason;
}

TEST(AugmentationDecisionTest, DriftGuardOnInliers) {
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis weak = Hyp(0, 2.0, 0.5, 19);
  AugmentationDecision d = DecideAugmentation(o, {weak}, weak, At(3.0), 10, {});
  EXPECT_FALSE(d.add);
  EXPECT_THAT(d.reason, HasSubstr("19"));
  const ViewHypothesis enough = Hyp(0, 2.0, 0.5, 20);
  EXPECT_TRUE(DecideAugmentation(o, {enough}, enough, At(3.0), 10, {}).add);
}

TEST(AugmentationDecisionTest, DriftGuardOnConfidence) {
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis weak = Hyp(0, 2.0, 0.19, 60);
  AugmentationDecision d = DecideAugmentation(o, {weak}, weak, At(3.0), 10, {});
  EXPECT_FALSE(d.add);
  EXPECT_THAT(d.reason, HasSubstr("t_c_augment"));
  const ViewHypothesis enough = Hyp(0, 2.0, 0.2, 60);
  EXPECT_TRUE(DecideAugmentation(o, {enough}, enough, At(3.0), 10, {}).add);
}

TEST(AugmentationDecisionTest, DisabledNeverAdds) {
  AugmentationOptions opt;
  opt.enabled = false;
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis best = Hyp(0, 3.0, 0.9, 200);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(10.0), 100, opt);
  EXPECT_FALSE(d.add);
  EXPECT_THAT(d.reason, HasSubstr("disabled"));
}

TEST(AugmentationDecisionTest, FullModelReplacesTheMostScaleRedundantView) {
  AugmentationOptions opt;
  opt.max_views = 4;
  // Scales 1, 1.5, 1.55, 3: view 2 (1.55) and view 1 (1.5) are the closest pair; either is the
  // most redundant, never the teach view.
  const Object o = MakeObject({1.0, 1.5, 1.55, 3.0}, true);
  const ViewHypothesis best = Hyp(3, 1.5);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(10.0), 10, opt);
  EXPECT_TRUE(d.add) << d.reason;
  EXPECT_TRUE(d.replace_view_index == 1 || d.replace_view_index == 2) << d.replace_view_index;
  EXPECT_EQ(d.replace_view_index, MostScaleRedundantView(o));
}

TEST(AugmentationDecisionTest, FullModelOfOnlyTheTeachViewCannotReplace) {
  AugmentationOptions opt;
  opt.max_views = 1;
  const Object o = MakeObject({1.0}, true);
  const ViewHypothesis best = Hyp(0, 2.0);
  const AugmentationDecision d = DecideAugmentation(o, {best}, best, At(10.0), 10, opt);
  EXPECT_FALSE(d.add);
}

TEST(MostScaleRedundantViewTest, PicksTheViewClosestInLogScaleNeverTheTeachView) {
  EXPECT_EQ(MostScaleRedundantView(MakeObject({1.0}, false)), -1);
  EXPECT_EQ(MostScaleRedundantView(MakeObject({1.0, 3.0}, false)), 1);
  // 0.5 and 2 are equally far from 1 in log scale; 2.1 is close to 2.
  const int r = MostScaleRedundantView(MakeObject({1.0, 0.5, 2.0, 2.1}, false));
  EXPECT_TRUE(r == 2 || r == 3) << r;
  // A view at nearly the teach scale is redundant with the teach view, which stays.
  EXPECT_EQ(MostScaleRedundantView(MakeObject({1.0, 2.0, 1.02, 4.0}, false)), 2);
}

TEST(AugmentationOptionsTest, DefaultsOfAlgorithmMd) {
  const AugmentationOptions o;
  EXPECT_TRUE(o.enabled);
  EXPECT_DOUBLE_EQ(o.h_min, 1.2);
  EXPECT_DOUBLE_EQ(o.d_min_m, 0.5);
  EXPECT_EQ(o.min_frame_gap, 5);
  EXPECT_EQ(o.min_inliers_for_new_view, 20);
  EXPECT_DOUBLE_EQ(o.t_c_augment, 0.2);
  EXPECT_EQ(o.max_views, 32);
  EXPECT_OK(o.Check());
}

TEST(AugmentationOptionsTest, CheckNamesTheFieldAndTheValue) {
  AugmentationOptions o;
  o.h_min = 0.8;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("h_min"), HasSubstr("0.8"))));
  o = AugmentationOptions();
  o.d_min_m = -1;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("d_min"), HasSubstr("-1"))));
  o = AugmentationOptions();
  o.max_views = 0;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("max_views"), HasSubstr("0"))));
  o = AugmentationOptions();
  o.t_c_augment = 1.25;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("t_c_augment"), HasSubstr("1.25"))));
  o = AugmentationOptions();
  o.min_frame_gap = -2;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("min_frame_gap"), HasSubstr("-2"))));
}

}  // namespace
}  // namespace reacq
