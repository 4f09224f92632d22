// core/geometry/homography: DLT fit, seeded RANSAC (Alg. 1) with the distortion-aware inlier test,
// scale measures and the sanity checks. Geometry is asserted as corner error in px against the
// known homography.
#include "core/geometry/homography.h"

#include "core/common/remainder.h"

#include <cmath>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::HomographyCornerError;
using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

const Polygon kViewBox = {{0, 0}, {240, 0}, {240, 180}, {0, 180}};

// A realistic frame_from_view: scaled, rotated, foreshortened, placed in a 640x480 frame.
Homography TrueHomography() {
  return testing::TiltAbout(25, -10, 600, {320, 240}) *
         testing::SimilarityAbout(1.3, 20, {120, 90}, {320, 240});
}

bool BitIdentical(const Homography& a, const Homography& b) {
  return std::memcmp(a.val, b.val, sizeof(a.val)) == 0;
}

struct Correspondences {
  std::vector<cv::Point2d> view;
  std::vector<cv::Point2d> frame_undistorted;
  std::vector<cv::Point2d> frame;  // observed
  std::vector<char> is_inlier;
};

// `n` view points in the view box; a fraction `outliers` of them get a random frame point, the
// others the true projection plus Gaussian noise (px), then distortion by `camera`.
Correspondences MakeCorrespondences(int n, double outliers, double noise_px, uint64_t seed,
                                    const Homography& truth, const CameraCalibration& camera) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0, 240), uy(0, 180), fx(0, 640), fy(0, 480),
      u01(0, 1);
  std::normal_distribution<double> noise(0, noise_px > 0 ? noise_px : 1);
  Correspondences c;
  for (int i = 0; i < n; ++i) {
    const cv::Point2d v(ux(rng), uy(rng));
    const bool inlier = u01(rng) >= outliers;
    cv::Point2d observed;
    if (inlier) {
      const cv::Point2d ideal = Apply(truth, v);
      observed = DistortPoint(camera, ideal);
      if (noise_px > 0) observed += cv::Point2d(noise(rng), noise(rng));
    } else {
      observed = cv::Point2d(fx(rng), fy(rng));
    }
    c.view.push_back(v);
    c.frame.push_back(observed);
    c.frame_undistorted.push_back(UndistortPoint(camera, observed));
    c.is_inlier.push_back(inlier ? 1 : 0);
  }
  return c;
}

RansacReport RunRansac(const Correspondences& c, const CameraCalibration& camera,
                 const RansacOptions& options = {}) {
  return EstimateHomographyRansac(c.view, c.frame_undistorted, c.frame, camera, options);
}

CameraCalibration WideAngle() {
  CameraCalibration cam;
  cam.fx = 420;
  cam.fy = 420;
  cam.cx = 318;
  cam.cy = 243;
  cam.distortion = {-0.33, 0.13, 0.0008, -0.0005, -0.025};
  return cam;
}

TEST(FitHomographyTest, ExactFromFourPoints) {
  const Homography truth = TrueHomography();
  const std::vector<cv::Point2d> from = {{0, 0}, {240, 0}, {240, 180}, {0, 180}};
  std::vector<cv::Point2d> to;
  for (const auto& p : from) to.push_back(Apply(truth, p));
  Homography h;
  ASSERT_TRUE(FitHomography(from, to, &h));
  EXPECT_LT(HomographyCornerError(h, truth, kViewBox), 1e-8);
  EXPECT_NEAR(h(2, 2), 1.0, 1e-12);  // normalised
}

TEST(FitHomographyTest, LeastSquaresOnNoisyPoints) {
  const Correspondences c = MakeCorrespondences(300, 0.0, 0.5, 3, TrueHomography(), {});
  Homography h;
  ASSERT_TRUE(FitHomography(c.view, c.frame, &h));
  EXPECT_LT(HomographyCornerError(h, TrueHomography(), kViewBox), 0.3);
}

TEST(FitHomographyTest, RejectsDegenerateInput) {
  Homography h;
  EXPECT_FALSE(FitHomography({{0, 0}, {1, 1}, {2, 2}}, {{0, 0}, {1, 1}, {2, 2}}, &h));  // n < 4
  EXPECT_FALSE(FitHomography({{0, 0}, {1, 1}, {2, 2}, {3, 3}},  // collinear
                             {{0, 0}, {2, 1}, {4, 2}, {6, 3}}, &h));
  EXPECT_FALSE(FitHomography({{0, 0}, {1, 0}, {1, 1}, {0, 1}}, {{0, 0}, {1, 0}, {1, 1}}, &h));
}

TEST(HomographyFromFourPointsTest, AgreesWithTheDltOnExactPoints) {
  // Several quadrilaterals, near the origin and far from it (pixel coordinates of a large frame).
  const Homography truths[] = {TrueHomography(),
                               testing::Translation(900, 700) * TrueHomography(),
                               testing::SimilarityAbout(0.3, 170, {120, 90}, {50, 60})};
  const cv::Point2d quads[][4] = {{{0, 0}, {240, 0}, {240, 180}, {0, 180}},
                                  {{13, 7}, {201, 33}, {188, 170}, {40, 150}},
                                  {{1000, 800}, {1290, 805}, {1250, 960}, {1010, 930}}};
  for (const Homography& truth : truths) {
    for (const auto& quad : quads) {
      cv::Point2d to[4];
      for (int k = 0; k < 4; ++k) to[k] = Apply(truth, quad[k]);
      Homography closed, dlt;
      ASSERT_TRUE(HomographyFromFourPoints(quad, to, &closed));
      ASSERT_TRUE(FitHomography(std::vector<cv::Point2d>(quad, quad + 4),
                                std::vector<cv::Point2d>(to, to + 4), &dlt));
      const Polygon box(quad, quad + 4);
      EXPECT_LT(HomographyCornerError(closed, truth, box), 1e-7);
      EXPECT_LT(HomographyCornerError(closed, dlt, kViewBox), 1e-6);
      EXPECT_NEAR(closed(2, 2), 1.0, 1e-12);
    }
  }
}

TEST(HomographyFromFourPointsTest, RejectsThreeCollinearPoints) {
  Homography h;
  const cv::Point2d square[4] = {{0, 0}, {100, 0}, {100, 100}, {0, 100}};
  const cv::Point2d collinear[4] = {{0, 0}, {50, 50}, {100, 100}, {0, 100}};
  const cv::Point2d coincident[4] = {{0, 0}, {0, 0}, {100, 100}, {0, 100}};
  EXPECT_FALSE(HomographyFromFourPoints(square, collinear, &h));
  EXPECT_FALSE(HomographyFromFourPoints(collinear, square, &h));
  EXPECT_FALSE(HomographyFromFourPoints(coincident, square, &h));
  EXPECT_TRUE(HomographyFromFourPoints(square, square, &h));
  EXPECT_LT(HomographyCornerError(h, Homography::eye(), kViewBox), 1e-9);
}

TEST(RansacTest, FewCorrespondencesAreEnumeratedExhaustively) {
  // 11 correspondences, 6 of them inliers: C(11, 4) = 330 <= N, so every sample is tried once and
  // the all-inlier samples (C(6, 4) = 15 of 330) are certain to be among them.
  Correspondences c = MakeCorrespondences(11, 0.0, 0.0, 5, TrueHomography(), {});
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> fx(0, 640), fy(0, 480);
  for (int i = 6; i < 11; ++i) {
    c.frame[i] = c.frame_undistorted[i] = cv::Point2d(fx(rng), fy(rng));
  }
  for (uint64_t seed : {0u, 1u, 2u}) {
    RansacOptions options;
    options.seed = seed;
    const RansacReport r = RunRansac(c, {}, options);
    ASSERT_TRUE(r.success);
    EXPECT_EQ(r.num_trials, 330);
    EXPECT_GE(r.num_inliers, 6);
    for (int i = 0; i < 6; ++i) EXPECT_TRUE(r.inlier_mask[i]) << i;
    EXPECT_LT(HomographyCornerError(r.frame_from_view, TrueHomography(), kViewBox), 1e-6);
  }
  // Above N distinct samples, N are drawn at random.
  RansacOptions few;
  few.num_iterations = 100;
  EXPECT_EQ(RunRansac(c, {}, few).num_trials, 100);
}

TEST(ApplyTest, PointAndPolygon) {
  const Homography t = testing::Translation(3, -2);
  EXPECT_EQ(Apply(t, cv::Point2d(1, 1)), cv::Point2d(4, -1));
  const Homography projective(1, 0, 0, 0, 1, 0, 0.001, 0, 1);
  const cv::Point2d q = Apply(projective, cv::Point2d(100, 50));
  EXPECT_NEAR(q.x, 100 / 1.1, 1e-12);
  EXPECT_NEAR(q.y, 50 / 1.1, 1e-12);
  const Polygon p = Apply(t, kViewBox);
  ASSERT_EQ(p.size(), 4u);
  EXPECT_EQ(p[2], cv::Point2d(243, 178));
}

// ---- RANSAC: a sweep over outlier ratio and noise, corner error against the truth.

struct RansacCase {
  double outliers;
  double noise_px;
  double max_corner_error_px;
  int iterations = 600;
};

class RansacSweepTest : public ::testing::TestWithParam<RansacCase> {};

TEST_P(RansacSweepTest, RecoversTheHomography) {
  const RansacCase& p = GetParam();
  const Correspondences c = MakeCorrespondences(250, p.outliers, p.noise_px, 11, TrueHomography(), {});
  RansacOptions options;
  options.num_iterations = p.iterations;
  const RansacReport r = RunRansac(c, {}, options);
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.num_trials, p.iterations);
  ASSERT_EQ(r.inlier_mask.size(), c.view.size());
  const double err = HomographyCornerError(r.frame_from_view, TrueHomography(), kViewBox);
  // The reference: least squares on exactly the true inliers (what a perfect classifier gives).
  std::vector<cv::Point2d> vi, fi;
  for (size_t i = 0; i < c.view.size(); ++i) {
    if (c.is_inlier[i]) {
      vi.push_back(c.view[i]);
      fi.push_back(c.frame[i]);
    }
  }
  Homography oracle;
  ASSERT_TRUE(FitHomography(vi, fi, &oracle));
  const double oracle_err = HomographyCornerError(oracle, TrueHomography(), kViewBox);
  std::cout << "[ransac] outliers " << p.outliers << " noise " << p.noise_px << " px: corner error "
            << err << " px (least squares on the true inliers: " << oracle_err << " px)\n";
  EXPECT_LT(err, p.max_corner_error_px) << "outliers " << p.outliers << " noise " << p.noise_px;
  // Refitting on the inliers should come close to that reference.
  EXPECT_LT(err, 2.0 * oracle_err + 1e-6) << "oracle " << oracle_err;
  // Every true inlier is found; outliers that happen to fall within t_d of the truth may count.
  int true_inliers = 0, found_true = 0, count = 0;
  for (size_t i = 0; i < c.view.size(); ++i) {
    true_inliers += c.is_inlier[i];
    found_true += c.is_inlier[i] && r.inlier_mask[i];
    count += r.inlier_mask[i];
  }
  EXPECT_EQ(count, r.num_inliers);
  EXPECT_GE(found_true, true_inliers * 0.99);
  EXPECT_LE(r.num_inliers, true_inliers + 0.05 * (c.view.size() - true_inliers) + 2);
  EXPECT_GE(r.mean_error_px, 0.0);
  EXPECT_LT(r.mean_error_px, 3.0 * p.noise_px + 0.5);
}

// With N = 600 draws of 4, an inlier ratio w leaves a chance (1 - w^4)^600 of never drawing an
// all-inlier sample: 2e-7 at 60% outliers, but 0.7% at 70% and 38% at 80%. Beyond 60% outliers
// the sweep raises N accordingly (8000 at 80%: 3e-6).
INSTANTIATE_TEST_SUITE_P(OutliersAndNoise, RansacSweepTest,
                         ::testing::Values(RansacCase{0.0, 0.0, 1e-6}, RansacCase{0.3, 0.0, 1e-6},
                                           RansacCase{0.6, 0.0, 1e-6},
                                           RansacCase{0.8, 0.0, 1e-6, 8000},
                                           RansacCase{0.0, 1.0, 0.5}, RansacCase{0.5, 1.0, 0.6},
                                           RansacCase{0.6, 2.0, 1.2},
                                           RansacCase{0.75, 2.0, 1.2, 4000}),
                         [](const ::testing::TestParamInfo<RansacCase>& param_info) {
                           const RansacCase& c = param_info.param;
                           return "outliers" + std::to_string(static_cast<int>(c.outliers * 100)) +
                                  "pct_noise" + std::to_string(static_cast<int>(c.noise_px * 10)) +
                                  "tenths_N" + std::to_string(c.iterations);
                         });

// Model selection (simpler_model_fraction) with a cap on what the simpler model may leave
// unexplained (simpler_model_max_unexplained, issue 30): a plane seen a little obliquely, with
// many correspondences. At the fraction alone an affine explains enough of them and is
// reported; with the cap at 5 the perspective's unexplained inliers are too many, and the
// homography is reported, closer to the truth (4.3 px -> 0.1 px at the corners when written).
// With few correspondences the cap changes nothing.
TEST(RansacTest, TheSimplerModelLeavesAtMostTheCapUnexplained) {
  constexpr double kTiltDeg = 6;  // at 1-4 degrees a similarity explains all 600, at 8 under 90%
  const Homography truth = testing::TiltAbout(kTiltDeg, 0, 600, {320, 240}) *
                           testing::SimilarityAbout(1.3, 10, {120, 90}, {320, 240});
  const Correspondences many = MakeCorrespondences(600, 0.0, 0.5, 9, truth, {});
  RansacOptions fraction;
  fraction.inlier_threshold_px = 10.0;
  fraction.simpler_model_fraction = 0.9;
  RansacOptions capped = fraction;
  capped.simpler_model_max_unexplained = 5;
  const RansacReport a = RunRansac(many, {}, fraction);
  const RansacReport b = RunRansac(many, {}, capped);
  ASSERT_TRUE(a.success && b.success);
  std::cout << "[simpler model] 600 correspondences: fraction alone dof " << a.model_dof
            << " corner error " << HomographyCornerError(a.frame_from_view, truth, kViewBox)
            << " px; capped dof " << b.model_dof << " corner error "
            << HomographyCornerError(b.frame_from_view, truth, kViewBox) << " px\n";
  EXPECT_LT(a.model_dof, 8);
  EXPECT_EQ(b.model_dof, 8);
  EXPECT_LT(HomographyCornerError(b.frame_from_view, truth, kViewBox),
            HomographyCornerError(a.frame_from_view, truth, kViewBox));
  const Correspondences few = MakeCorrespondences(20, 0.0, 0.5, 9, truth, {});
  EXPECT_EQ(RunRansac(few, {}, fraction).model_dof, RunRansac(few, {}, capped).model_dof);
}

TEST(RansacTest, SameInputAndSeedGiveBitIdenticalOutput) {
  const Correspondences c = MakeCorrespondences(200, 0.5, 1.0, 5, TrueHomography(), {});
  RansacOptions o;
  o.seed = 1234;
  const RansacReport a = RunRansac(c, {}, o);
  const RansacReport b = RunRansac(c, {}, o);
  ASSERT_TRUE(a.success);
  EXPECT_TRUE(BitIdentical(a.frame_from_view, b.frame_from_view));
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.num_inliers, b.num_inliers);
  EXPECT_EQ(std::memcmp(&a.mean_error_px, &b.mean_error_px, sizeof(double)), 0);
}

TEST(RansacTest, AnotherSeedStillFindsTheSameModel) {
  const Correspondences c = MakeCorrespondences(200, 0.5, 0.5, 5, TrueHomography(), {});
  for (uint64_t seed : {0ull, 1ull, 99ull, 0xFFFFFFFFFFFFull}) {
    RansacOptions o;
    o.seed = seed;
    const RansacReport r = RunRansac(c, {}, o);
    ASSERT_TRUE(r.success) << seed;
    EXPECT_LT(HomographyCornerError(r.frame_from_view, TrueHomography(), kViewBox), 0.5) << seed;
  }
}

// The AVX-512 scoring (where the CPU has it) gives what the scalar loop gives, bit for bit: the
// same hypotheses win, so the same model, inliers and error.
TEST(RansacTest, VectorScoringIsBitIdenticalToTheScalarLoop) {
  RansacOptions fewer;  // and with 60 trials, where a worse hypothesis may win
  fewer.num_iterations = 60;
  int compared = 0;
  for (const int n : {9, 13, 57, 200, 203}) {
    for (const double outliers : {0.0, 0.5, 0.85}) {
      for (const RansacOptions& o : {RansacOptions{}, fewer}) {
        const Correspondences c =
            MakeCorrespondences(n, outliers, 1.5, 100 + n, TrueHomography(), {});
        AllowVectorRansacScoringForTesting(false);
        const RansacReport scalar = RunRansac(c, {}, o);
        const bool has = AllowVectorRansacScoringForTesting(true);
        if (!has) GTEST_SKIP() << "no AVX-512 on this CPU: only the scalar loop runs";
        const RansacReport vector = RunRansac(c, {}, o);
        SCOPED_TRACE(::testing::Message() << n << " correspondences, outliers " << outliers);
        ASSERT_EQ(vector.success, scalar.success);
        EXPECT_EQ(vector.num_trials, scalar.num_trials);
        EXPECT_EQ(vector.num_inliers, scalar.num_inliers);
        EXPECT_EQ(vector.inlier_mask, scalar.inlier_mask);
        EXPECT_TRUE(BitIdentical(vector.frame_from_view, scalar.frame_from_view));
        EXPECT_EQ(std::memcmp(&vector.mean_error_px, &scalar.mean_error_px, sizeof(double)), 0);
        compared += scalar.success;
      }
    }
  }
  EXPECT_GE(compared, 20);
}

TEST(RansacTest, FewerThanFourCorrespondencesFail) {
  Correspondences c = MakeCorrespondences(3, 0.0, 0.0, 1, TrueHomography(), {});
  EXPECT_FALSE(RunRansac(c, {}).success);
  c = MakeCorrespondences(0, 0.0, 0.0, 1, TrueHomography(), {});
  EXPECT_FALSE(RunRansac(c, {}).success);
}

TEST(RansacTest, MismatchedInputSizesFailWithoutCrashing) {
  Correspondences c = MakeCorrespondences(20, 0.0, 0.0, 1, TrueHomography(), {});
  c.frame.pop_back();
  EXPECT_FALSE(RunRansac(c, {}).success);
}

TEST(RansacTest, PureNoiseGivesNoLargeConsensus) {
  const Correspondences c = MakeCorrespondences(200, 1.0, 0.0, 8, TrueHomography(), {});
  const RansacReport r = RunRansac(c, {});
  EXPECT_LT(r.num_inliers, 20);
}

TEST(RansacTest, InlierThresholdIsInObservedPixels) {
  // One correspondence sits 8 px from its true projection: an inlier at t_d = 10, not at 5.
  Correspondences c = MakeCorrespondences(60, 0.0, 0.0, 2, TrueHomography(), {});
  c.frame[0] += cv::Point2d(8, 0);
  c.frame_undistorted[0] = c.frame[0];
  RansacOptions o;
  RansacReport r = RunRansac(c, {}, o);
  ASSERT_TRUE(r.success);
  EXPECT_TRUE(r.inlier_mask[0]);
  EXPECT_EQ(r.num_inliers, 60);
  o.inlier_threshold_px = 5;
  r = RunRansac(c, {}, o);
  ASSERT_TRUE(r.success);
  EXPECT_FALSE(r.inlier_mask[0]);
  EXPECT_EQ(r.num_inliers, 59);
}

TEST(RansacTest, DistortedFrameCameraStillRecoversTheHomography) {
  // Frame points are observed through a wide-angle lens: the homography holds between the view
  // and the *undistorted* frame, and the inlier test re-distorts each projection (Alg. 1 l. 11).
  // The view spreads over the whole frame (2.5x), so the periphery is strongly distorted.
  const CameraCalibration cam = WideAngle();
  const Homography truth = testing::SimilarityAbout(2.5, 5, {120, 90}, {320, 240});
  const Correspondences c = MakeCorrespondences(250, 0.4, 0.7, 21, truth, cam);
  const RansacReport r = RunRansac(c, cam);
  ASSERT_TRUE(r.success);
  EXPECT_LT(HomographyCornerError(r.frame_from_view, truth, kViewBox), 0.5);
  int true_inliers = 0, found = 0;
  for (size_t i = 0; i < c.view.size(); ++i) {
    true_inliers += c.is_inlier[i];
    found += c.is_inlier[i] && r.inlier_mask[i];
  }
  EXPECT_GE(found, 0.99 * true_inliers);

  // The same points without the camera: the projections are compared with observed (distorted)
  // points without re-distortion, so the periphery falls out of t_d. This is what makes the
  // distortion-aware test matter on a wide-angle lens.
  const RansacReport ignorant = RunRansac(c, CameraCalibration{});
  EXPECT_LT(ignorant.num_inliers, 0.8 * r.num_inliers);
}

TEST(RansacTest, DistortionAwareDeterminism) {
  const CameraCalibration cam = WideAngle();
  const Correspondences c = MakeCorrespondences(150, 0.5, 1.0, 4, TrueHomography(), cam);
  const RansacReport a = RunRansac(c, cam);
  const RansacReport b = RunRansac(c, cam);
  EXPECT_TRUE(BitIdentical(a.frame_from_view, b.frame_from_view));
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
}

TEST(RansacOptionsTest, DefaultsAreThePapers) {
  const RansacOptions o;
  EXPECT_EQ(o.num_iterations, 600);
  EXPECT_EQ(o.inlier_threshold_px, 10.0);
  EXPECT_EQ(o.seed, 0u);
  EXPECT_OK(o.Check());
}

TEST(RansacOptionsTest, CheckNamesTheFieldAndTheValue) {
  RansacOptions o;
  o.num_iterations = 0;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("num_iterations"), HasSubstr("0"))));
  o = RansacOptions();
  o.inlier_threshold_px = -2.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("inlier_threshold_px"), HasSubstr("-2.5"))));
  o = RansacOptions();
  o.inlier_threshold_px = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("inlier_threshold_px"), HasSubstr("nan"))));
  o = RansacOptions();
  o.refit_rounds = -1;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("refit_rounds"), HasSubstr("-1"))));
}

// ---- Scale measures.

TEST(ScaleTest, SimilarityScale) {
  const Homography h2 = testing::SimilarityAbout(2.0, 37, {10, 10}, {300, 200});
  EXPECT_NEAR(LinearScale(h2, {0, 0}), 2.0, 1e-12);
  EXPECT_NEAR(SymmetricScale(h2, {0, 0}), 2.0, 1e-12);
  const Homography half = testing::SimilarityAbout(0.5, -80, {10, 10}, {300, 200});
  EXPECT_NEAR(LinearScale(half, {50, 70}), 0.5, 1e-12);
  EXPECT_NEAR(SymmetricScale(half, {50, 70}), 2.0, 1e-12);
  EXPECT_NEAR(SymmetricScale(Homography::eye(), {5, 5}), 1.0, 1e-12);
}

TEST(ScaleTest, ProjectiveScaleIsTheLocalJacobian) {
  const Homography h = TrueHomography();
  const cv::Point2d at(100, 60);
  const double e = 1e-4;
  const cv::Point2d dx = (Apply(h, at + cv::Point2d(e, 0)) - Apply(h, at - cv::Point2d(e, 0))) / (2 * e);
  const cv::Point2d dy = (Apply(h, at + cv::Point2d(0, e)) - Apply(h, at - cv::Point2d(0, e))) / (2 * e);
  const double numeric = std::sqrt(std::abs(dx.x * dy.y - dx.y * dy.x));
  EXPECT_NEAR(LinearScale(h, at), numeric, 1e-6);
  // Independent of the overall scale of the matrix.
  EXPECT_NEAR(LinearScale(h * 3.0, at), numeric, 1e-6);
}

// ---- Sanity checks of hypotheses.

TEST(DegeneracyTest, SaneHomographyPasses) {
  EXPECT_EQ(HomographyDegeneracy(TrueHomography(), kViewBox, 640, 480, {}), "");
  EXPECT_EQ(HomographyDegeneracy(testing::Translation(100, 100), kViewBox, 640, 480, {}), "");
}

TEST(DegeneracyTest, MirrorIsRejected) {
  const Homography mirror(-1, 0, 400, 0, 1, 100, 0, 0, 1);
  EXPECT_NE(HomographyDegeneracy(mirror, kViewBox, 640, 480, {}), "");
}

TEST(DegeneracyTest, AreaRatioOutsideLimitsIsRejected) {
  // Linear scale 0.2 -> area ratio 1/25 < 1/16.
  const Homography tiny = testing::SimilarityAbout(0.2, 0, {120, 90}, {320, 240});
  EXPECT_NE(HomographyDegeneracy(tiny, kViewBox, 640, 480, {}), "");
  // Linear scale 0.3 -> area ratio 0.09 > 1/16: sane.
  const Homography small = testing::SimilarityAbout(0.3, 0, {120, 90}, {320, 240});
  EXPECT_EQ(HomographyDegeneracy(small, kViewBox, 640, 480, {}), "");
  // A tiny view gesture blown up 4.5x linearly (area x20) inside the frame.
  const Polygon small_box = {{0, 0}, {40, 0}, {40, 30}, {0, 30}};
  const Homography big = testing::SimilarityAbout(4.5, 0, {20, 15}, {320, 240});
  EXPECT_NE(HomographyDegeneracy(big, small_box, 640, 480, {}), "");
}

TEST(DegeneracyTest, MostlyOutsideTheFrameIsRejected) {
  const Homography off = testing::Translation(560, 50);  // 80 of 240 px wide inside
  EXPECT_NE(HomographyDegeneracy(off, kViewBox, 640, 480, {}), "");
  const Homography partly = testing::Translation(450, 50);  // 190 of 240 inside
  EXPECT_EQ(HomographyDegeneracy(partly, kViewBox, 640, 480, {}), "");
}

TEST(DegeneracyTest, FoldedOrBehindTheCameraIsRejected) {
  // The line w = 0 crosses the gesture: part of it maps behind the camera.
  const Homography through(1, 0, 0, 0, 1, 0, -0.01, 0, 1);
  EXPECT_NE(HomographyDegeneracy(through, kViewBox, 640, 480, {}), "");
  // A quadrilateral gesture whose image is a bow-tie (non-convex) under a fitted homography.
  const std::vector<cv::Point2d> from = {{0, 0}, {240, 0}, {240, 180}, {0, 180}};
  const std::vector<cv::Point2d> to = {{100, 100}, {300, 100}, {120, 300}, {280, 300}};
  Homography bow;
  if (FitHomography(from, to, &bow)) {
    EXPECT_NE(HomographyDegeneracy(bow, kViewBox, 640, 480, {}), "");
  }
}

// The homography that maps the four corners of `from` onto `to` (exact).
Homography FromCorners(const Polygon& from, const Polygon& to) {
  Homography h;
  EXPECT_TRUE(FitHomography(from, to, &h));
  return h;
}

TEST(DegeneracyTest, DepthRatioLimitRejectsASliverAndKeepsRealPerspective) {
  HomographySanityOptions o;
  o.max_depth_ratio = 2.5;
  // tld_car, frame 142 (the car is elsewhere): the 90x39 teach box blown into a 780x66 sliver
  // from x = -471, from 14 inliers; convex, and its area ratio and the share inside the 320x240
  // frame pass the other checks.
  const Polygon car_box = {{142, 125}, {232, 125}, {232, 164}, {142, 164}};
  const Homography sliver = FromCorners(
      car_box, {{180.63, 153.11}, {293.07, 182.14}, {308.75, 218.98}, {-470.98, 200.07}});
  HomographySanityOptions no_limit = o;
  no_limit.max_depth_ratio = 0.0;
  EXPECT_EQ(HomographyDegeneracy(sliver, car_box, 320, 240, no_limit), "");
  EXPECT_THAT(HomographyDegeneracy(sliver, car_box, 320, 240, o), HasSubstr("depth ratio"));

  // Oxford graf 1 -> 6 (a 60-degree viewpoint change of a planar wall): the central half of
  // image 1 mapped by the published homography. Real perspective, kept.
  const Polygon graf_gesture = {{200, 160}, {600, 160}, {600, 480}, {200, 480}};
  const Homography graf6 = FromCorners(
      graf_gesture, {{395.50, 186.78}, {463.85, 292.78}, {304.23, 553.21}, {203.18, 495.41}});
  EXPECT_EQ(HomographyDegeneracy(graf6, graf_gesture, 800, 640, o), "");

  // A plane turned 60 degrees about the vertical axis through the gesture's centre, at
  // `distance` gesture widths from a camera that sees it fronto-parallel in the view: the far
  // side is (d + 0.43) / (d - 0.43) times as far as the near side. At 2 widths (1.55) it is kept;
  // at 0.7 widths (4.2) it is rejected.
  const auto turned = [&](double distance) {
    const double f = 240.0 * distance;  // the gesture is 240 px wide in the view
    const double c = std::cos(60.0 * M_PI / 180.0), s = std::sin(60.0 * M_PI / 180.0);
    Polygon to;
    for (const auto& p : kViewBox) {
      const double x = (p.x - 120.0) / 240.0, y = (p.y - 90.0) / 240.0;  // gesture widths
      const double xr = c * x, zr = distance - s * x;
      to.push_back({320.0 + f * xr / zr, 240.0 + f * y / zr});
    }
    return FromCorners(kViewBox, to);
  };
  EXPECT_EQ(HomographyDegeneracy(turned(2.0), kViewBox, 640, 480, o), "");
  EXPECT_EQ(HomographyDegeneracy(turned(0.7), kViewBox, 640, 480, no_limit), "");
  EXPECT_THAT(HomographyDegeneracy(turned(0.7), kViewBox, 640, 480, o), HasSubstr("depth ratio"));
  // The 25-degree tilt of the other tests, and any affine map (ratio 1), pass.
  EXPECT_EQ(HomographyDegeneracy(TrueHomography(), kViewBox, 640, 480, o), "");
  EXPECT_EQ(HomographyDegeneracy(testing::SimilarityAbout(1.5, 30, {120, 90}, {320, 240}),
                                 kViewBox, 640, 480, o),
            "");
}

TEST(DegeneracyTest, AnisotropyLimitRejectsAShearedSliverAndKeepsRealViewpointChange) {
  // A similarity stretches equally in every direction; an affine map diag(3, 1) by 3 against 1.
  EXPECT_NEAR(Anisotropy(testing::SimilarityAbout(1.5, 30, {120, 90}, {320, 240}), {30, 40}),
              1.0, 1e-9);
  Homography stretch = Homography::eye();
  stretch(0, 0) = 3.0;
  EXPECT_NEAR(Anisotropy(stretch, {30, 40}), 3.0, 1e-9);
  // A singular map (everything onto a line) is infinitely anisotropic.
  Homography flat = Homography::eye();
  flat(1, 1) = 0.0;
  EXPECT_TRUE(std::isinf(Anisotropy(flat, {30, 40})));

  HomographySanityOptions o;
  o.max_anisotropy = 4.0;
  // Oxford graf 1 -> 6 (60 degrees, the published homography on the central half): 3.65
  // at the centre (4.0 at the corners, where perspective adds to it).
  const Polygon graf_gesture = {{200, 160}, {600, 160}, {600, 480}, {200, 480}};
  const Homography graf6 = FromCorners(
      graf_gesture, {{395.50, 186.78}, {463.85, 292.78}, {304.23, 553.21}, {203.18, 495.41}});
  EXPECT_GT(Anisotropy(graf6, {400, 320}), 1.5);
  EXPECT_LT(Anisotropy(graf6, {400, 320}), 4.0);
  EXPECT_EQ(HomographyDegeneracy(graf6, graf_gesture, 800, 640, o), "");
  // A 240x180 gesture sheared into a parallelogram with 20-degree corners (the shape of a
  // cross-detection among 1,000 distractors, otb_liquor frame 831): no perspective at all, so the
  // depth ratio passes it; the anisotropy limit does not.
  const double shear = 1.0 / std::tan(20.0 * M_PI / 180.0);
  Polygon sheared;
  for (const auto& p : kViewBox) sheared.push_back({100 + p.x + shear * p.y * 0.5, 50 + p.y * 0.5});
  const Homography sliver = FromCorners(kViewBox, sheared);
  HomographySanityOptions no_limit = o;
  no_limit.max_anisotropy = 0.0;
  no_limit.max_depth_ratio = 2.5;
  EXPECT_EQ(HomographyDegeneracy(sliver, kViewBox, 2000, 1000, no_limit), "");
  EXPECT_THAT(HomographyDegeneracy(sliver, kViewBox, 2000, 1000, o), HasSubstr("anisotropy"));
}

TEST(DegeneracyTest, NonFiniteHomographyIsRejected) {
  Homography h = Homography::eye();
  h(0, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(HomographyDegeneracy(h, kViewBox, 640, 480, {}), "");
}

TEST(SanityOptionsTest, CheckRejectsBadRanges) {
  HomographySanityOptions o;
  EXPECT_OK(o.Check());
  o.min_area_ratio = 20;  // above max
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("20")));
  o = HomographySanityOptions();
  o.min_inside_fraction = 1.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("min_inside_fraction"), HasSubstr("1.5"))));
  o = HomographySanityOptions();
  o.max_depth_ratio = 0.0;  // off: ALGORITHM.md's checks only
  EXPECT_OK(o.Check());
  o.max_depth_ratio = 0.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("max_depth_ratio"), HasSubstr("0.5"))));
  o.max_depth_ratio = 1.0;
  EXPECT_OK(o.Check());
  o = HomographySanityOptions();
  o.max_anisotropy = 0.0;  // off: ALGORITHM.md's checks only
  EXPECT_OK(o.Check());
  o.max_anisotropy = 0.9;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("max_anisotropy"), HasSubstr("0.9"))));
  o.max_anisotropy = 1.0;
  EXPECT_OK(o.Check());
}

TEST(CountDistinctPointsTest, PointsAtOneLocationCountOnce) {
  // SIFT's repeated keypoints (one per orientation) sit at the same position; keypoints a pixel
  // apart are the same evidence too; points 1.5 px apart are two locations.
  const std::vector<cv::Point2d> p = {{10, 10}, {10, 10}, {10.6, 10.6}, {40, 10},
                                      {41.5, 10}, {40, 40}, {10, 10}};
  EXPECT_EQ(CountDistinctPoints(p, {}, 1.0, 0), 4);  // (10,10) x4, (40,10), (41.5,10), (40,40)
  EXPECT_EQ(CountDistinctPoints(p, {}, 0.0, 0), 5);  // exact repeats only
  EXPECT_EQ(CountDistinctPoints(p, {}, 2.0, 0), 3);  // 40 and 41.5 merge
  // The mask selects the inliers; the count stops at the bar.
  EXPECT_EQ(CountDistinctPoints(p, {1, 1, 1, 0, 0, 0, 1}, 1.0, 0), 1);
  EXPECT_EQ(CountDistinctPoints(p, {0, 0, 0, 1, 1, 1, 0}, 1.0, 0), 3);
  EXPECT_EQ(CountDistinctPoints(p, {}, 1.0, 2), 2);
  EXPECT_EQ(CountDistinctPoints({}, {}, 1.0, 0), 0);
}

TEST(ExactRemainderTest, EqualsTheModuloOperator) {
  // RANSAC's sample indices: the same values as %, so the same hypotheses.
  uint64_t state = 12345;
  auto next = [&] {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  const uint64_t kMax = ~static_cast<uint64_t>(0);
  std::vector<uint64_t> divisors = {1, 2, 3, 4, 5, 7, 12, 13, 600, 1023, 1024, 1025, 65535,
                                    65536, 1000003, uint64_t{1} << 32, (uint64_t{1} << 32) + 1,
                                    kMax / 3, kMax - 1, kMax};
  for (int i = 0; i < 200; ++i) divisors.push_back(1 + next() % 100000);
  for (const uint64_t d : divisors) {
    const ExactRemainder mod(d);
    for (const uint64_t x : {uint64_t{0}, uint64_t{1}, d - 1, d, d + 1, kMax - 1, kMax}) {
      ASSERT_EQ(mod(x), x % d) << x << " % " << d;
    }
    for (int k = 0; k < 2000; ++k) {
      const uint64_t x = next();
      ASSERT_EQ(mod(x), x % d) << x << " % " << d;
    }
  }
}

}  // namespace
}  // namespace reacq
