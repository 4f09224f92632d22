#include "tests/eval/metrics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace reacq::eval {
namespace {

TEST(BoxIoUTest, HandComputedCases) {
  const Box a{0, 0, 10, 10};
  EXPECT_DOUBLE_EQ(BoxIoU(a, a), 1.0);
  // Half overlap along x: intersection 50, union 150.
  EXPECT_DOUBLE_EQ(BoxIoU(a, Box{5, 0, 10, 10}), 50.0 / 150.0);
  // Contained: 25 / 100.
  EXPECT_DOUBLE_EQ(BoxIoU(a, Box{2, 2, 5, 5}), 0.25);
  // Corner overlap 5x5: 25 / (100 + 100 - 25).
  EXPECT_DOUBLE_EQ(BoxIoU(a, Box{5, 5, 10, 10}), 25.0 / 175.0);
  // Symmetric.
  EXPECT_DOUBLE_EQ(BoxIoU(Box{5, 5, 10, 10}, a), BoxIoU(a, Box{5, 5, 10, 10}));
}

TEST(BoxIoUTest, DisjointTouchingAndEmptyBoxesScoreZero) {
  const Box a{0, 0, 10, 10};
  EXPECT_EQ(BoxIoU(a, Box{20, 20, 5, 5}), 0.0);
  EXPECT_EQ(BoxIoU(a, Box{10, 0, 10, 10}), 0.0);  // shares an edge only
  EXPECT_EQ(BoxIoU(a, Box{0, 0, 0, 10}), 0.0);
  EXPECT_EQ(BoxIoU(Box{}, Box{}), 0.0);
  EXPECT_EQ(BoxIoU(a, Box{0, 0, -5, 10}), 0.0);
}

TEST(BoxIoUTest, NegativeCoordinatesOutsideTheImageCount) {
  // tld_car's ground truth leaves the image (x < 0): boxes are not clipped.
  EXPECT_DOUBLE_EQ(BoxIoU(Box{-20, 0, 40, 10}, Box{-20, 0, 20, 10}), 0.5);
}

TEST(BoundingBoxTest, OfAPolygon) {
  const Box b = BoundingBoxOf({{3, 4}, {10, 2}, {8, 9}, {1, 7}});
  EXPECT_DOUBLE_EQ(b.x, 1);
  EXPECT_DOUBLE_EQ(b.y, 2);
  EXPECT_DOUBLE_EQ(b.w, 9);
  EXPECT_DOUBLE_EQ(b.h, 7);
  EXPECT_EQ(BoundingBoxOf({}).area(), 0.0);
}

TEST(ScaleBinTest, EdgesBelongToTheUpperBin) {
  EXPECT_EQ(ScaleBin(0.1), 0);
  EXPECT_EQ(ScaleBin(0.4999), 0);
  EXPECT_EQ(ScaleBin(0.5), 1);
  EXPECT_EQ(ScaleBin(0.79), 1);
  EXPECT_EQ(ScaleBin(0.8), 2);
  EXPECT_EQ(ScaleBin(1.0), 2);
  EXPECT_EQ(ScaleBin(1.2499), 2);
  EXPECT_EQ(ScaleBin(1.25), 3);
  EXPECT_EQ(ScaleBin(1.99), 3);
  EXPECT_EQ(ScaleBin(2.0), 4);
  EXPECT_EQ(ScaleBin(21.0), 4);
  EXPECT_STREQ(ScaleBinLabel(0), "<0.5");
  EXPECT_STREQ(ScaleBinLabel(2), "0.8-1.25");
  EXPECT_STREQ(ScaleBinLabel(4), ">2");
}

TEST(ScaleBinTest, LinearSizeIsTheGeometricMeanOfTheSides) {
  EXPECT_DOUBLE_EQ(LinearSize(Box{0, 0, 4, 9}), 6.0);
  // A box 2x as wide and 2x as tall is at scale 2; a 4x area is scale 2 too.
  const double teach = LinearSize(Box{0, 0, 90, 39});
  EXPECT_EQ(ScaleBin(LinearSize(Box{0, 0, 180, 78}) / teach), 4);
  EXPECT_EQ(ScaleBin(LinearSize(Box{0, 0, 45, 39}) / teach), 1);  // sqrt(0.5) = 0.707
}

TEST(MatchFrameTest, OneDetectionOnTheTruthIsATruePositive) {
  const FrameMatch m = MatchFrame({{Box{1, 0, 10, 10}, 0.9}}, {Box{0, 0, 10, 10}});
  EXPECT_EQ(m.num_tp, 1);
  EXPECT_EQ(m.num_fp, 0);
  EXPECT_EQ(m.truth_of_detection[0], 0);
  EXPECT_NEAR(m.iou_of_detection[0], 90.0 / 110.0, 1e-12);
  EXPECT_TRUE(m.truth_matched[0]);
  EXPECT_TRUE(m.truth_centre_hit[0]);
}

TEST(MatchFrameTest, IoUExactlyHalfCountsAndJustBelowDoesNot) {
  // [0,10]x[0,10] vs [0,15]x[0,10]... IoU = 100 / 150 = 0.667; use a 20-wide box: 100/200 = 0.5.
  EXPECT_EQ(MatchFrame({{Box{0, 0, 20, 10}, 1}}, {Box{0, 0, 10, 10}}).num_tp, 1);
  EXPECT_EQ(MatchFrame({{Box{0, 0, 20.01, 10}, 1}}, {Box{0, 0, 10, 10}}).num_tp, 0);
}

TEST(MatchFrameTest, ADuplicateDetectionIsAFalsePositive) {
  const FrameMatch m =
      MatchFrame({{Box{0, 0, 10, 10}, 0.5}, {Box{1, 1, 10, 10}, 0.8}}, {Box{0, 0, 10, 10}});
  EXPECT_EQ(m.num_tp, 1);
  EXPECT_EQ(m.num_fp, 1);
  // The more confident one takes the truth, even though the other overlaps it more.
  EXPECT_EQ(m.truth_of_detection[1], 0);
  EXPECT_EQ(m.truth_of_detection[0], -1);
  EXPECT_DOUBLE_EQ(m.iou_of_detection[0], 1.0);  // best IoU with any truth, for the record
}

TEST(MatchFrameTest, EachDetectionTakesTheTruthItOverlapsMost) {
  const FrameMatch m = MatchFrame({{Box{100, 0, 10, 10}, 0.9}, {Box{0, 0, 10, 10}, 0.8}},
                                  {Box{0, 0, 10, 10}, Box{101, 0, 10, 10}});
  EXPECT_EQ(m.num_tp, 2);
  EXPECT_EQ(m.truth_of_detection[0], 1);
  EXPECT_EQ(m.truth_of_detection[1], 0);
}

TEST(MatchFrameTest, WrongPlaceIsAFalsePositiveAndAMiss) {
  const FrameMatch m = MatchFrame({{Box{50, 50, 10, 10}, 0.9}}, {Box{0, 0, 10, 10}});
  EXPECT_EQ(m.num_tp, 0);
  EXPECT_EQ(m.num_fp, 1);
  EXPECT_FALSE(m.truth_matched[0]);
  EXPECT_FALSE(m.truth_centre_hit[0]);
}

TEST(MatchFrameTest, CentreInBoxWithoutEnoughOverlap) {
  // A detection 4x too large centred on the truth: IoU 1/16, but its centre is inside.
  const FrameMatch m = MatchFrame({{Box{-15, -15, 40, 40}, 1}}, {Box{0, 0, 10, 10}});
  EXPECT_EQ(m.num_tp, 0);
  EXPECT_TRUE(m.truth_centre_hit[0]);
}

TEST(MatchFrameTest, NoTruthMakesEveryDetectionFalse) {
  const FrameMatch m = MatchFrame({{Box{0, 0, 10, 10}, 1}, {Box{5, 5, 3, 3}, 1}}, {});
  EXPECT_EQ(m.num_tp, 0);
  EXPECT_EQ(m.num_fp, 2);
}

TEST(AccumulateTest, ASmallHandMadeSequence) {
  const Box teach{0, 0, 10, 10};
  const double teach_size = LinearSize(teach);
  Counts c;
  // 1: hit at scale 1 (IoU 0.81).
  EXPECT_EQ(AccumulateFrame({{Box{1, 1, 9, 9}, 0.7}}, Box{0, 0, 10, 10}, teach_size, &c),
            FrameOutcome::kHit);
  // 2: miss at scale 3.
  EXPECT_EQ(AccumulateFrame({}, Box{0, 0, 30, 30}, teach_size, &c), FrameOutcome::kMiss);
  // 3: wrong place at scale 0.4.
  EXPECT_EQ(AccumulateFrame({{Box{50, 50, 4, 4}, 0.3}}, Box{0, 0, 4, 4}, teach_size, &c),
            FrameOutcome::kWrongPlace);
  // 4: absent, nothing reported.
  EXPECT_EQ(AccumulateFrame({}, std::nullopt, teach_size, &c), FrameOutcome::kCorrectReject);
  // 5: absent, one detection.
  EXPECT_EQ(AccumulateFrame({{Box{0, 0, 10, 10}, 0.2}}, std::nullopt, teach_size, &c),
            FrameOutcome::kFalseOnAbsent);
  // 6: hit at scale 3 (exact), plus a false one.
  EXPECT_EQ(AccumulateFrame({{Box{0, 0, 30, 30}, 0.9}, {Box{90, 90, 5, 5}, 0.1}}, Box{0, 0, 30, 30},
                            teach_size, &c),
            FrameOutcome::kHitAndFalse);

  EXPECT_EQ(c.frames, 6);
  EXPECT_EQ(c.truth, 4);
  EXPECT_EQ(c.tp, 2);
  EXPECT_EQ(c.fp, 3);
  EXPECT_EQ(c.absent_frames, 2);
  EXPECT_EQ(c.fp_on_absent, 1);
  EXPECT_EQ(c.centre_hits, 2);
  EXPECT_EQ(c.bin_truth[0], 1);  // scale 0.4
  EXPECT_EQ(c.bin_truth[2], 1);  // scale 1
  EXPECT_EQ(c.bin_truth[4], 2);  // scale 3
  EXPECT_EQ(c.bin_tp[2], 1);
  EXPECT_EQ(c.bin_tp[4], 1);

  const Rates r = ComputeRates(c);
  EXPECT_DOUBLE_EQ(r.precision, 2.0 / 5.0);
  EXPECT_DOUBLE_EQ(r.recall, 2.0 / 4.0);
  EXPECT_DOUBLE_EQ(r.f1, 2 * 0.4 * 0.5 / (0.4 + 0.5));
  EXPECT_DOUBLE_EQ(r.centre_recall, 0.5);
  EXPECT_NEAR(r.mean_iou, (0.81 + 1.0) / 2, 1e-12);
  EXPECT_DOUBLE_EQ(r.bin_recall[0], 0.0);
  EXPECT_TRUE(std::isnan(r.bin_recall[1]));
  EXPECT_DOUBLE_EQ(r.bin_recall[2], 1.0);
  EXPECT_DOUBLE_EQ(r.bin_recall[4], 0.5);
}

TEST(RatesTest, UndefinedRatesAreNanAndF1IsZeroWhenNothingIsFound) {
  Counts c;
  Rates r = ComputeRates(c);
  EXPECT_TRUE(std::isnan(r.precision));
  EXPECT_TRUE(std::isnan(r.recall));
  EXPECT_TRUE(std::isnan(r.f1));
  EXPECT_TRUE(std::isnan(r.mean_iou));
  c.truth = 10;
  c.frames = 10;
  r = ComputeRates(c);
  EXPECT_TRUE(std::isnan(r.precision));  // nothing reported
  EXPECT_DOUBLE_EQ(r.recall, 0.0);
  EXPECT_DOUBLE_EQ(r.f1, 0.0);
}

TEST(CountsTest, AddSumsEverything) {
  Counts a, b;
  a.frames = 3;
  a.truth = 2;
  a.tp = 1;
  a.fp = 1;
  a.tp_iou_sum = 0.7;
  a.bin_truth[2] = 2;
  a.bin_tp[2] = 1;
  b.frames = 4;
  b.truth = 4;
  b.tp = 3;
  b.fp = 0;
  b.tp_iou_sum = 2.4;
  b.bin_truth[2] = 4;
  b.bin_tp[2] = 3;
  b.absent_frames = 1;
  b.fp_on_absent = 0;
  a.Add(b);
  EXPECT_EQ(a.frames, 7);
  EXPECT_EQ(a.truth, 6);
  EXPECT_EQ(a.tp, 4);
  EXPECT_EQ(a.fp, 1);
  EXPECT_DOUBLE_EQ(a.tp_iou_sum, 3.1);
  EXPECT_EQ(a.bin_truth[2], 6);
  EXPECT_EQ(a.bin_tp[2], 4);
  EXPECT_EQ(a.absent_frames, 1);
  // Overall rates are micro-averaged (sums of counts), as the paper's Table 1.
  EXPECT_DOUBLE_EQ(ComputeRates(a).recall, 4.0 / 6.0);
}

}  // namespace
}  // namespace reacq::eval
