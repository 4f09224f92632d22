// core/matching: view-to-frame correspondences by normalised dot product >= s_min, one per view
// feature, with the optional distinctiveness (ratio) test; and their geometry on real SIFT.
#include "core/matching/matcher.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "core/matching/simd.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

// Unit row = cos(a) e_i + sin(a) e_j.
void SetRow(cv::Mat* m, int row, int i, int j, double a) {
  m->row(row).setTo(0);
  m->at<float>(row, i) = static_cast<float>(std::cos(a));
  m->at<float>(row, j) += static_cast<float>(std::sin(a));
}

cv::Mat RandomUnitRows(int n, uint64_t seed) {
  cv::Mat m(n, kDescriptorSize, CV_32F);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0.0, 1.0);
  for (int r = 0; r < n; ++r) m.row(r) /= cv::norm(m.row(r));
  return m;
}

TEST(MatchExhaustiveTest, IdenticalDescriptorsMatchThemselves) {
  // Random positive rows are all fairly similar (like SIFT): the best match must still be exact.
  const cv::Mat d = RandomUnitRows(50, 3);
  const std::vector<Correspondence> m = MatchExhaustive(d, d, {});
  ASSERT_EQ(m.size(), 50u);
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(m[i].view_index, i);  // view order
    EXPECT_EQ(m[i].frame_index, i);
    EXPECT_NEAR(m[i].similarity, 1.0, 1e-5);
  }
}

// The paper's rule (s_min 0.9, no ratio test); the structs hold the product's (0.8, 0.85).
MatchOptions PaperRule() {
  MatchOptions o;
  o.min_similarity = 0.9;
  o.max_distance_ratio = 1.0;
  return o;
}

TEST(MatchExhaustiveTest, SimilarityThresholdSMin) {
  cv::Mat view(2, kDescriptorSize, CV_32F), frame(2, kDescriptorSize, CV_32F);
  SetRow(&view, 0, 0, 1, 0.0);
  SetRow(&view, 1, 10, 11, 0.0);
  SetRow(&frame, 0, 0, 1, std::acos(0.91));   // similarity 0.91 to view 0
  SetRow(&frame, 1, 10, 11, std::acos(0.89));  // similarity 0.89 to view 1
  const std::vector<Correspondence> m = MatchExhaustive(view, frame, PaperRule());
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].view_index, 0);
  EXPECT_EQ(m[0].frame_index, 0);
  EXPECT_NEAR(m[0].similarity, 0.91, 1e-5);
  MatchOptions loose;
  loose.min_similarity = 0.85;
  EXPECT_EQ(MatchExhaustive(view, frame, loose).size(), 2u);
}

TEST(MatchExhaustiveTest, KeepsOnlyTheBestFrameFeaturePerViewFeature) {
  cv::Mat view(1, kDescriptorSize, CV_32F), frame(4, kDescriptorSize, CV_32F);
  SetRow(&view, 0, 0, 1, 0.0);
  SetRow(&frame, 0, 0, 1, std::acos(0.93));
  SetRow(&frame, 1, 0, 1, std::acos(0.99));
  SetRow(&frame, 2, 0, 2, std::acos(0.95));
  SetRow(&frame, 3, 5, 6, 0.0);
  const std::vector<Correspondence> m = MatchExhaustive(view, frame, {});
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].frame_index, 1);
  EXPECT_NEAR(m[0].similarity, 0.99, 1e-5);
}

TEST(MatchExhaustiveTest, RatioTestDropsAmbiguousMatches) {
  cv::Mat view(2, kDescriptorSize, CV_32F), frame(3, kDescriptorSize, CV_32F);
  SetRow(&view, 0, 0, 1, 0.0);
  SetRow(&view, 1, 20, 21, 0.0);
  // View 0: two nearly equal candidates (ambiguous). View 1: one clear candidate.
  SetRow(&frame, 0, 0, 1, std::acos(0.97));
  SetRow(&frame, 1, 0, 2, std::acos(0.965));
  SetRow(&frame, 2, 20, 21, std::acos(0.99));
  EXPECT_EQ(MatchExhaustive(view, frame, PaperRule()).size(), 2u);  // the paper: no ratio test
  EXPECT_EQ(MatchExhaustive(view, frame, {}).size(), 1u);  // the product's 0.85
  MatchOptions ratio;
  ratio.max_distance_ratio = 0.8;
  const std::vector<Correspondence> m = MatchExhaustive(view, frame, ratio);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].view_index, 1);
  EXPECT_EQ(m[0].frame_index, 2);
}

TEST(MatchExhaustiveTest, EmptyInputsGiveNoMatches) {
  const cv::Mat some = RandomUnitRows(5, 1);
  const cv::Mat none(0, kDescriptorSize, CV_32F);
  EXPECT_TRUE(MatchExhaustive(none, some, {}).empty());
  EXPECT_TRUE(MatchExhaustive(some, none, {}).empty());
}

TEST(MatchExhaustiveTest, ManyViewFeaturesAcrossBlocks) {
  // More view rows than one internal block: indices must stay right.
  const cv::Mat frame = RandomUnitRows(400, 7);
  cv::Mat view(300, kDescriptorSize, CV_32F);
  for (int r = 0; r < 300; ++r) frame.row((r * 7) % 400).copyTo(view.row(r));
  const std::vector<Correspondence> m = MatchExhaustive(view, frame, {});
  ASSERT_EQ(m.size(), 300u);
  for (int r = 0; r < 300; ++r) {
    EXPECT_EQ(m[r].view_index, r);
    EXPECT_EQ(m[r].frame_index, (r * 7) % 400);
  }
}

TEST(MatchExhaustiveTest, SiftMatchesAreGeometricallyRight) {
  // Teach view vs. a rotated, scaled frame with clutter and noise: most correspondences agree
  // with the known homography to within a couple of px.
  const cv::Mat texture = testing::MakeTexture(600, 450, 1);
  const Polygon gesture = testing::DefaultGesture(600, 450);
  const testing::TeachFrame tf = testing::MakeTeachFrame(texture, gesture, {});
  testing::SceneOptions so;
  so.frame_from_texture = testing::SimilarityAbout(0.55, 35, {300, 225}, {330, 250});
  so.photometric.noise_sigma = 2.0;
  const testing::Scene scene = testing::MakeScene(texture, gesture, so);
  StatusOr<FeatureSet> teach = ExtractFeatures(tf.image, {});
  StatusOr<FeatureSet> frame = ExtractFeatures(scene.image, {});
  ASSERT_OK(teach);
  ASSERT_OK(frame);
  const FeatureSet view = SelectFeatures(*teach, KeypointsInPolygon(*teach, tf.gesture_teach));
  const std::vector<Correspondence> m = MatchExhaustive(
      NormalizeDescriptors(view.descriptors), NormalizeDescriptors(frame->descriptors), PaperRule());
  const Homography frame_from_teach = scene.frame_from_texture * tf.teach_from_texture.inv();
  int good = 0;
  for (const Correspondence& c : m) {
    ASSERT_GE(c.view_index, 0);
    ASSERT_LT(c.view_index, view.size());
    ASSERT_GE(c.frame_index, 0);
    ASSERT_LT(c.frame_index, frame->size());
    EXPECT_GE(c.similarity, 0.9f);
    const cv::Point2d expected = Apply(frame_from_teach, view.points[c.view_index]);
    if (cv::norm(frame->points[c.frame_index] - expected) < 2.0) ++good;
  }
  EXPECT_GT(m.size(), 100u);
  EXPECT_GT(good, 0.9 * static_cast<double>(m.size())) << good << " of " << m.size();
}

// The 8-bit rule gives MatchExhaustive's correspondences on real SIFT descriptors, with and
// without the ratio test, including a zero descriptor row on either side (never matched).
TEST(MatchExhaustiveU8Test, SameCorrespondencesAsTheFloatRuleOnRealSift) {
  const cv::Mat texture = testing::MakeTexture(600, 450, 3);
  const Polygon gesture = testing::DefaultGesture(600, 450);
  const testing::TeachFrame tf = testing::MakeTeachFrame(texture, gesture, {});
  testing::SceneOptions so;
  so.frame_from_texture = testing::SimilarityAbout(0.7, 20, {300, 225}, {330, 250});
  so.photometric.noise_sigma = 3.0;
  const testing::Scene scene = testing::MakeScene(texture, gesture, so);
  StatusOr<FeatureSet> teach = ExtractFeatures(tf.image, {});
  StatusOr<FeatureSet> frame = ExtractFeatures(scene.image, {});
  ASSERT_OK(teach);
  ASSERT_OK(frame);
  cv::Mat view_u8 = teach->descriptors.clone();
  cv::Mat frame_u8 = frame->descriptors.clone();
  ASSERT_GT(view_u8.rows, 200);
  ASSERT_GT(frame_u8.rows, 200);
  view_u8.row(5).setTo(0);
  frame_u8.row(7).setTo(0);
  const ExactFrame exact(frame_u8);
  EXPECT_EQ(exact.rows(), frame_u8.rows);
  MatchOptions ratio;
  ratio.max_distance_ratio = 0.8;
  MatchOptions loose;
  loose.min_similarity = 0.6;
  // Every kernel this CPU has; view row counts that leave 0-3 rows past the VNNI kernel's groups
  // of four, and fewer than four.
  int kernels_run = 0;
  for (const U8Kernel kernel : {U8Kernel::kVnni, U8Kernel::kAvx2, U8Kernel::kGeneric}) {
    if (!ForceU8KernelForTesting(kernel)) {
      std::printf("the CPU has no kernel %d: not tested here\n", static_cast<int>(kernel));
      continue;
    }
    ++kernels_run;
    for (const int rows : {view_u8.rows, view_u8.rows - 1, view_u8.rows - 2, view_u8.rows - 3, 3}) {
      const cv::Mat view = view_u8.rowRange(0, rows);
      for (const MatchOptions& o : {MatchOptions{}, ratio, loose}) {
        SCOPED_TRACE(::testing::Message() << "kernel " << static_cast<int>(kernel) << ", " << rows
                                        << " view rows, s_min " << o.min_similarity);
        const std::vector<Correspondence> f =
            MatchExhaustive(NormalizeDescriptors(view), NormalizeDescriptors(frame_u8), o);
        const std::vector<Correspondence> u = MatchExhaustiveU8(view, exact, o);
        if (rows > 20) {
          ASSERT_GT(f.size(), 20u);
        }
        ASSERT_EQ(u.size(), f.size());
        for (size_t i = 0; i < f.size(); ++i) {
          EXPECT_EQ(u[i].view_index, f[i].view_index);
          EXPECT_EQ(u[i].frame_index, f[i].frame_index);
          EXPECT_NEAR(u[i].similarity, f[i].similarity, 1e-5);
          EXPECT_NE(u[i].view_index, 5);
          EXPECT_NE(u[i].frame_index, 7);
        }
      }
    }
  }
  ForceU8KernelForTesting(U8Kernel::kBest);
  EXPECT_GE(kernels_run, 1);
  EXPECT_TRUE(MatchExhaustiveU8(cv::Mat(0, kDescriptorSize, CV_8U), exact, {}).empty());
  EXPECT_TRUE(MatchExhaustiveU8(view_u8, ExactFrame(cv::Mat(0, kDescriptorSize, CV_8U)), {}).empty());
}

TEST(DotsU8Test, EveryKernelGivesThePlainIntegerDotProducts) {
  // The index's leaf scan: m 8-bit rows against n widened rows, row-major out. Values up to 255
  // (the extremes of the 16-bit products), row counts that leave 0-3 rows past the VNNI groups.
  cv::RNG rng(11);
  cv::Mat view(13, kDescriptorSize, CV_8U), frame(9, kDescriptorSize, CV_8U);
  rng.fill(view, cv::RNG::UNIFORM, 0, 256);
  rng.fill(frame, cv::RNG::UNIFORM, 0, 256);
  view.row(2).setTo(255);
  frame.row(4).setTo(255);
  std::vector<int16_t> widened(frame.total());
  std::copy(frame.data, frame.data + frame.total(), widened.begin());
  int kernels_run = 0;
  for (const U8Kernel kernel : {U8Kernel::kVnni, U8Kernel::kAvx2, U8Kernel::kGeneric}) {
    if (!ForceU8KernelForTesting(kernel)) continue;
    ++kernels_run;
    for (const int m : {1, 3, 4, 5, 8, 13}) {
      for (const int n : {1, 2, 9}) {
        std::vector<int32_t> out(static_cast<size_t>(m) * n, -1);
        DotsU8(view.data, m, widened.data(), n, out.data());
        for (int r = 0; r < m; ++r) {
          for (int j = 0; j < n; ++j) {
            int32_t want = 0;
            for (int k = 0; k < kDescriptorSize; ++k) {
              want += static_cast<int32_t>(view.at<uint8_t>(r, k)) * frame.at<uint8_t>(j, k);
            }
            ASSERT_EQ(out[static_cast<size_t>(r) * n + j], want)
                << "kernel " << static_cast<int>(kernel) << ", m " << m << ", n " << n << ", row "
                << r << ", frame row " << j;
          }
        }
      }
    }
  }
  ForceU8KernelForTesting(U8Kernel::kBest);
  EXPECT_GE(kernels_run, 1);
}

#if defined(__x86_64__)
TEST(SimdTest, TheAvxFloatDotIsTheSse2OneBitForBit) {
  // The index's tree descent uses DotF32Avx where the CPU has AVX: the same leaves only if every
  // dot product is the same float. Unit rows, rows of mixed signs and magnitudes, and the tree's
  // centre-like rows.
  if (!simd::CpuHasAvx()) GTEST_SKIP() << "no AVX on this CPU";
  cv::RNG rng(5);
  int compared = 0;
  for (int t = 0; t < 2000; ++t) {
    float a[kDescriptorSize], b[kDescriptorSize];
    for (int k = 0; k < kDescriptorSize; ++k) {
      const double scale = t % 3 == 0 ? 1.0 : std::pow(10.0, rng.uniform(-6.0, 6.0));
      a[k] = static_cast<float>(rng.uniform(-1.0, 1.0) * scale);
      b[k] = static_cast<float>(t % 2 ? rng.uniform(0.0, 1.0) : rng.uniform(-1.0, 1.0) * scale);
    }
    const float x = simd::DotF32(a, b, kDescriptorSize);
    const float y = simd::DotF32Avx(a, b, kDescriptorSize);
    ASSERT_EQ(std::memcmp(&x, &y, sizeof x), 0) << "trial " << t << ": " << x << " vs " << y;
    ++compared;
  }
  EXPECT_EQ(compared, 2000);
}
#endif

TEST(MatchOptionsTest, CheckNamesTheFieldAndTheValue) {
  EXPECT_OK(MatchOptions().Check());
  MatchOptions o;
  o.min_similarity = 1.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("min_similarity"), HasSubstr("1.5"))));
  o = MatchOptions();
  o.min_similarity = -0.2;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("-0.2")));
  o = MatchOptions();
  o.max_distance_ratio = 0;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("max_distance_ratio"), HasSubstr("0"))));
}

}  // namespace
}  // namespace reacq
