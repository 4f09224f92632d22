// core/reasoning: the confidence of ALGORITHM.md, one detection per model, overlap resolution.
#include "core/reasoning/reasoning.h"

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

ViewHypothesis Hyp(int64_t object, int view_index, double confidence, int inliers = 30) {
  ViewHypothesis h;
  h.object_id = object;
  h.view_index = view_index;
  h.view_id = 100 * object + view_index;
  h.confidence = confidence;
  h.num_inliers = inliers;
  h.num_matches = inliers + 5;
  h.frame_from_view = testing::Translation(view_index, object);
  h.polygon = {{0, 0}, {10, 0}, {10, 10}, {0, 10}};
  return h;
}

Detection Det(int64_t object, double confidence, const Polygon& polygon) {
  Detection d;
  d.object_id = object;
  d.name = "object " + std::to_string(object);
  d.confidence = confidence;
  d.polygon = polygon;
  return d;
}

Polygon Box(double x, double y, double w, double h) {
  return {{x, y}, {x + w, y}, {x + w, y + h}, {x, y + h}};
}

TEST(ConfidenceTest, FormulaOfAlgorithmMd) {
  const double alpha = 1.0 / 12.0;
  // Many inliers: the plain proportion.
  EXPECT_DOUBLE_EQ(Confidence(60, 200, alpha), 0.3);
  EXPECT_DOUBLE_EQ(Confidence(12, 100, alpha), 0.12);  // exactly 1/alpha: no discount
  // Few inliers: discounted by alpha * inliers.
  EXPECT_DOUBLE_EQ(Confidence(6, 10, alpha), 0.6 * 0.5);
  EXPECT_DOUBLE_EQ(Confidence(1, 1, alpha), 1.0 / 12.0);
  // All features inliers, plenty of them: 1.
  EXPECT_DOUBLE_EQ(Confidence(50, 50, alpha), 1.0);
}

TEST(ConfidenceTest, RisesWithInliersUnlikeThePrintedFormula) {
  // The paper's printed c = k / (|v| min(alpha k, 1)) would fall as k grows below 1/alpha.
  double previous = 0;
  for (int k = 1; k <= 40; ++k) {
    const double c = Confidence(k, 40, 1.0 / 12.0);
    EXPECT_GT(c, previous) << k;
    previous = c;
  }
}

TEST(ConfidenceTest, DegenerateInputsGiveZero) {
  EXPECT_EQ(Confidence(0, 100, 1.0 / 12.0), 0.0);
  EXPECT_EQ(Confidence(10, 0, 1.0 / 12.0), 0.0);
  EXPECT_EQ(Confidence(-3, 10, 1.0 / 12.0), 0.0);
}

TEST(ConfidenceOptionsTest, DefaultsAndCheck) {
  const ConfidenceOptions o;
  EXPECT_DOUBLE_EQ(o.alpha, 1.0 / 12.0);
  EXPECT_DOUBLE_EQ(o.t_c, 0.10);
  EXPECT_OK(o.Check());
  ConfidenceOptions bad;
  bad.alpha = 0;
  EXPECT_THAT(bad.Check(),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("alpha"), HasSubstr("0"))));
  bad = ConfidenceOptions();
  bad.t_c = 1.5;
  EXPECT_THAT(bad.Check(),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("t_c"), HasSubstr("1.5"))));
}

// The weak-evidence tests (issue 11): below weak_confidence a hypothesis needs the inlier ratio
// and the bounded stretch; at or above it, or with the tests off (zeros, the paper), anything
// verified passes.
TEST(WeakEvidenceTest, OnlyWeakHypothesesAreHeldToTheRatioAndTheStretch) {
  ReasoningOptions o;
  EXPECT_NE(WeakEvidenceFailure(0.11, 10, 100, 9.0, o), "") << "on in the struct (the product)";
  o.weak_confidence = 0.0;
  o.weak_min_inlier_ratio = 0.0;
  o.weak_max_anisotropy = 0.0;
  EXPECT_EQ(WeakEvidenceFailure(0.11, 10, 100, 9.0, o), "") << "off";
  o.weak_confidence = 0.2;
  o.weak_min_inlier_ratio = 0.3;
  o.weak_max_anisotropy = 2.0;
  EXPECT_OK(o.Check());
  EXPECT_EQ(WeakEvidenceFailure(0.15, 15, 30, 1.5, o), "");
  EXPECT_EQ(WeakEvidenceFailure(0.15, 9, 30, 2.0, o), "");  // both at their bounds
  EXPECT_THAT(WeakEvidenceFailure(0.15, 19, 114, 1.0, o),
              AllOf(HasSubstr("19 of 114"), HasSubstr("0.3")));
  EXPECT_THAT(WeakEvidenceFailure(0.15, 19, 40, 2.76, o),
              AllOf(HasSubstr("anisotropy 2.76"), HasSubstr("above 2")));
  EXPECT_THAT(WeakEvidenceFailure(0.15, 19, 40, std::nan(""), o), HasSubstr("anisotropy"));
  // At or above weak_confidence: not weak.
  EXPECT_EQ(WeakEvidenceFailure(0.2, 19, 114, 9.0, o), "");
  EXPECT_EQ(WeakEvidenceFailure(0.9, 100, 1000, 9.0, o), "");
  // Each test off on its own.
  o.weak_max_anisotropy = 0.0;
  EXPECT_EQ(WeakEvidenceFailure(0.15, 19, 40, 9.0, o), "");
  o.weak_min_inlier_ratio = 0.0;
  EXPECT_EQ(WeakEvidenceFailure(0.15, 1, 400, 9.0, o), "");
  // Validation.
  o.weak_min_inlier_ratio = 1.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("weak_min_inlier_ratio")));
  o.weak_min_inlier_ratio = 0.3;
  o.weak_max_anisotropy = 0.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("weak_max_anisotropy")));
}

TEST(BestPerModelTest, OneHypothesisPerModelTheMostConfident) {
  const std::vector<ViewHypothesis> in = {Hyp(1, 0, 0.3), Hyp(1, 1, 0.6), Hyp(1, 2, 0.2),
                                          Hyp(2, 0, 0.15), Hyp(2, 3, 0.4)};
  const std::vector<ViewHypothesis> out = BestPerModel(in, {});
  ASSERT_EQ(out.size(), 2u);
  for (const ViewHypothesis& h : out) {
    if (h.object_id == 1) {
      EXPECT_EQ(h.view_index, 1);
      EXPECT_DOUBLE_EQ(h.confidence, 0.6);
      EXPECT_EQ(h.frame_from_view, testing::Translation(1, 1));  // carries its own homography
    } else {
      EXPECT_EQ(h.object_id, 2);
      EXPECT_EQ(h.view_index, 3);
    }
  }
}

TEST(BestPerModelTest, ModelBelowTcMatchIsNotReported) {
  ReasoningOptions o;
  o.t_c_match = 0.25;
  const std::vector<ViewHypothesis> out =
      BestPerModel({Hyp(1, 0, 0.2), Hyp(1, 1, 0.24), Hyp(2, 0, 0.25)}, o);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].object_id, 2);  // >= t_c_match is visible
}

TEST(BestPerModelTest, TiesPreferMoreInliersThenLowerViewIndex) {
  std::vector<ViewHypothesis> out = BestPerModel({Hyp(1, 2, 0.5, 40), Hyp(1, 1, 0.5, 60)}, {});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].view_index, 1);
  out = BestPerModel({Hyp(1, 3, 0.5, 40), Hyp(1, 2, 0.5, 40)}, {});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].view_index, 2);
  // Order of the input does not matter.
  out = BestPerModel({Hyp(1, 2, 0.5, 40), Hyp(1, 3, 0.5, 40)}, {});
  EXPECT_EQ(out[0].view_index, 2);
}

TEST(BestPerModelTest, NoHypothesesNoDetections) {
  EXPECT_TRUE(BestPerModel({}, {}).empty());
}

TEST(ResolveOverlapsTest, OverlappingModelsKeepTheMoreConfident) {
  // IoU of the two boxes = 0.81 / 1.19 ~ 0.68 >= 0.5.
  const std::vector<Detection> out =
      ResolveOverlaps({Det(1, 0.3, Box(0, 0, 100, 100)), Det(2, 0.45, Box(10, 10, 100, 100))}, {});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].object_id, 2);
}

TEST(ResolveOverlapsTest, BothAboveTheHighConfidenceBarSurvive) {
  const std::vector<Detection> out =
      ResolveOverlaps({Det(1, 0.7, Box(0, 0, 100, 100)), Det(2, 0.9, Box(10, 10, 100, 100))}, {});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].object_id, 2);  // sorted by confidence
  EXPECT_EQ(out[1].object_id, 1);
}

TEST(ResolveOverlapsTest, TheIncumbentKeepsItsPlaceUnlessClearlyBeaten) {
  const std::vector<Detection> both = {Det(1, 0.40, Box(0, 0, 100, 100)),
                                       Det(2, 0.45, Box(5, 5, 100, 100))};
  // Object 1 was reported there on the last frame: 0.40 x 1.25 > 0.45, it stays.
  const std::vector<ReportedRegion> last = {{1, Box(2, 2, 100, 100)}};
  std::vector<Detection> out = ResolveOverlaps(both, {}, last);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].object_id, 1);
  // Without the incumbent (or elsewhere on the frame), the more confident wins.
  out = ResolveOverlaps(both, {});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].object_id, 2);
  out = ResolveOverlaps(both, {}, {{1, Box(300, 300, 100, 100)}});
  EXPECT_EQ(out[0].object_id, 2);
  // Clearly more confident (0.55 > 0.40 x 1.25): the challenger wins.
  out = ResolveOverlaps({Det(1, 0.40, Box(0, 0, 100, 100)), Det(2, 0.55, Box(5, 5, 100, 100))},
                        {}, last);
  EXPECT_EQ(out[0].object_id, 2);
  ReasoningOptions off;
  off.incumbent_margin = 1.0;
  out = ResolveOverlaps(both, off, last);
  EXPECT_EQ(out[0].object_id, 2);
}

TEST(ResolveOverlapsTest, SmallOverlapDoesNotCompete) {
  // IoU = 0.25 * 100^2 / (2 * 100^2 - 2500) ~ 0.14 < 0.5.
  const std::vector<Detection> out =
      ResolveOverlaps({Det(1, 0.2, Box(0, 0, 100, 100)), Det(2, 0.4, Box(50, 50, 100, 100))}, {});
  EXPECT_EQ(out.size(), 2u);
}

TEST(ResolveOverlapsTest, SortedByConfidenceAndChainsResolved) {
  // 3 overlaps 2 (IoU 0.67), 2 overlaps 1 (0.67), 1 and 3 compete less (0.43). 3 is most
  // confident, so 2 is dropped; 1 is then compared with the kept detections only, and stays.
  const std::vector<Detection> out = ResolveOverlaps(
      {Det(1, 0.2, Box(0, 0, 100, 100)), Det(2, 0.3, Box(20, 0, 100, 100)),
       Det(3, 0.4, Box(40, 0, 100, 100)), Det(4, 0.35, Box(400, 300, 50, 50))},
      {});
  std::vector<int64_t> ids;
  for (const Detection& d : out) ids.push_back(d.object_id);
  EXPECT_EQ(ids, (std::vector<int64_t>{3, 4, 1}));
}

TEST(ResolveOverlapsTest, OverlapThresholdIsAnOption) {
  ReasoningOptions o;
  o.overlap_iou = 0.1;
  EXPECT_EQ(
      ResolveOverlaps({Det(1, 0.2, Box(0, 0, 100, 100)), Det(2, 0.4, Box(50, 50, 100, 100))}, o)
          .size(),
      1u);
}

TEST(ReasoningOptionsTest, DefaultsAndCheck) {
  const ReasoningOptions o;
  EXPECT_DOUBLE_EQ(o.t_c_match, 0.10);
  EXPECT_DOUBLE_EQ(o.overlap_iou, 0.5);
  EXPECT_DOUBLE_EQ(o.sanity.min_area_ratio, 1.0 / 16.0);
  EXPECT_DOUBLE_EQ(o.sanity.max_area_ratio, 16.0);
  EXPECT_OK(o.Check());
  ReasoningOptions bad;
  bad.t_c_match = -0.1;
  EXPECT_THAT(bad.Check(), StatusIs(StatusCode::kInvalidArgument,
                                    AllOf(HasSubstr("t_c_match"), HasSubstr("-0.1"))));
  bad = ReasoningOptions();
  bad.overlap_iou = 0;
  EXPECT_THAT(bad.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("overlap_iou")));
  bad = ReasoningOptions();
  bad.sanity.min_inside_fraction = 2;
  EXPECT_THAT(bad.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("min_inside_fraction")));
}

}  // namespace
}  // namespace reacq
