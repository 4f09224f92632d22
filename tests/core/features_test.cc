// core/features: SIFT extraction (positions in frame px, descriptors), keypoints inside a
// gesture, descriptor normalisation, image decoding.
#include "core/features/features.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::HasSubstrNoCase;
using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

cv::Mat Texture(int w = 400, int h = 300, uint64_t seed = 21) {
  return testing::MakeTexture(w, h, seed);
}

// Mean residual (vector) and mean distance between the keypoints of `b` and the keypoints of `a`
// mapped by `b_from_a`, over mutual nearest descriptor neighbours whose positions agree within
// 2 px (a handful of border keypoints have no counterpart).
struct Residual {
  cv::Point2d mean;
  double mean_distance = 0;
  int n = 0;
};

Residual CompareKeypoints(const FeatureSet& a, const FeatureSet& b,
                          const std::function<cv::Point2d(const cv::Point2d&)>& b_from_a) {
  const cv::Mat na = NormalizeDescriptors(a.descriptors);
  const cv::Mat nb = NormalizeDescriptors(b.descriptors);
  const cv::Mat sim = na * nb.t();
  Residual r;
  for (int i = 0; i < sim.rows; ++i) {
    cv::Point best;
    double s;
    cv::minMaxLoc(sim.row(i), nullptr, &s, nullptr, &best);
    if (s < 0.95) continue;
    const cv::Point2d d = b.points[best.x] - b_from_a(a.points[i]);
    if (cv::norm(d) > 2.0) continue;
    r.mean += d;
    r.mean_distance += cv::norm(d);
    ++r.n;
  }
  if (r.n > 0) {
    r.mean *= 1.0 / r.n;
    r.mean_distance /= r.n;
  }
  return r;
}

TEST(ExtractFeaturesTest, EmptyImageIsInvalidArgument) {
  EXPECT_THAT(ExtractFeatures(cv::Mat(), {}),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("empty")));
}

TEST(ExtractFeaturesTest, UnsupportedDepthIsInvalidArgument) {
  cv::Mat f(100, 100, CV_32F, cv::Scalar(0.5));
  EXPECT_THAT(ExtractFeatures(f, {}), StatusIs(StatusCode::kInvalidArgument, HasSubstr("depth")));
}

TEST(ExtractFeaturesTest, LayoutOfTheFeatureSet) {
  const cv::Mat t = Texture();
  StatusOr<FeatureSet> f = ExtractFeatures(t, {});
  ASSERT_OK(f);
  EXPECT_EQ(f->image_width, 400);
  EXPECT_EQ(f->image_height, 300);
  ASSERT_GT(f->size(), 200);
  EXPECT_EQ(f->descriptors.rows, f->size());
  EXPECT_EQ(f->descriptors.cols, kDescriptorSize);
  EXPECT_EQ(f->descriptors.type(), CV_8U);
  EXPECT_EQ(static_cast<int>(f->scales.size()), f->size());
  for (int i = 0; i < f->size(); ++i) {
    EXPECT_GE(f->points[i].x, -0.5);
    EXPECT_GE(f->points[i].y, -0.5);
    EXPECT_LE(f->points[i].x, 399.5);
    EXPECT_LE(f->points[i].y, 299.5);
    EXPECT_GT(f->scales[i], 0.f);
  }
}

TEST(ExtractFeaturesTest, ColourGreyAndSixteenBitAgree) {
  const cv::Mat colour = Texture();
  cv::Mat grey, grey16;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey16, CV_16U, 257.0);
  StatusOr<FeatureSet> a = ExtractFeatures(colour, {});
  StatusOr<FeatureSet> b = ExtractFeatures(grey, {});
  StatusOr<FeatureSet> c = ExtractFeatures(grey16, {});
  ASSERT_OK(a);
  ASSERT_OK(b);
  ASSERT_OK(c);
  ASSERT_EQ(a->size(), b->size());
  ASSERT_EQ(a->size(), c->size());
  EXPECT_EQ(a->points, b->points);
  EXPECT_EQ(a->points, c->points);
  EXPECT_EQ(cv::norm(a->descriptors, b->descriptors, cv::NORM_INF), 0.0);
}

TEST(ExtractFeaturesTest, DeterministicAcrossCalls) {
  const cv::Mat t = Texture();
  StatusOr<FeatureSet> a = ExtractFeatures(t, {});
  StatusOr<FeatureSet> b = ExtractFeatures(t, {});
  ASSERT_OK(a);
  ASSERT_OK(b);
  EXPECT_EQ(a->points, b->points);
  EXPECT_EQ(cv::norm(a->descriptors, b->descriptors, cv::NORM_INF), 0.0);
}

TEST(ExtractFeaturesTest, FlatImageHasNoKeypoints) {
  StatusOr<FeatureSet> f = ExtractFeatures(testing::MakeFlatImage(320, 240), {});
  ASSERT_OK(f);
  EXPECT_EQ(f->size(), 0);
  EXPECT_EQ(f->descriptors.cols, kDescriptorSize);
}

TEST(ExtractFeaturesTest, MaxFeaturesKeepsTheStrongest) {
  FeatureOptions o;
  o.max_features = 50;
  StatusOr<FeatureSet> f = ExtractFeatures(Texture(), o);
  ASSERT_OK(f);
  EXPECT_LE(f->size(), 55);  // OpenCV keeps ties at the cut
  EXPECT_GE(f->size(), 45);
}

TEST(ExtractFeaturesTest, LowerContrastThresholdGivesMoreKeypoints) {
  FeatureOptions paper;  // the paper's 0.04 against the product's 0.02
  paper.contrast_threshold = 0.04;
  FeatureOptions low;
  low.contrast_threshold = 0.02;
  StatusOr<FeatureSet> a = ExtractFeatures(Texture(), paper);
  StatusOr<FeatureSet> b = ExtractFeatures(Texture(), low);
  ASSERT_OK(a);
  ASSERT_OK(b);
  EXPECT_GT(b->size(), a->size());
}

TEST(KeypointGeometryTest, TranslatedImageGivesTranslatedKeypoints) {
  // Crop the same texture at two integer offsets: keypoints move by exactly the offset.
  const cv::Mat t = Texture(460, 340);
  const cv::Mat a = t(cv::Rect(0, 0, 400, 300)).clone();
  const cv::Mat b = t(cv::Rect(13, 7, 400, 300)).clone();
  StatusOr<FeatureSet> fa = ExtractFeatures(a, {});
  StatusOr<FeatureSet> fb = ExtractFeatures(b, {});
  ASSERT_OK(fa);
  ASSERT_OK(fb);
  const Residual r = CompareKeypoints(*fa, *fb, [](const cv::Point2d& p) {
    return p - cv::Point2d(13, 7);
  });
  ASSERT_GT(r.n, 150);
  EXPECT_LT(cv::norm(r.mean), 0.05) << r.mean;
  EXPECT_LT(r.mean_distance, 0.1);
}

TEST(KeypointGeometryTest, KeypointsAreUnbiasedInPixelCentreCoordinates) {
  // A 180-degree rotation maps pixel (x, y) to (W-1-x, H-1-y) exactly; a position bias b in the
  // detector shows up as a residual of 2b. Corner error budgets of a few px need b << 0.1 px.
  const cv::Mat a = Texture();
  cv::Mat b;
  cv::rotate(a, b, cv::ROTATE_180);
  StatusOr<FeatureSet> fa = ExtractFeatures(a, {});
  StatusOr<FeatureSet> fb = ExtractFeatures(b, {});
  ASSERT_OK(fa);
  ASSERT_OK(fb);
  const Residual r = CompareKeypoints(*fa, *fb, [](const cv::Point2d& p) {
    return cv::Point2d(399 - p.x, 299 - p.y);
  });
  ASSERT_GT(r.n, 100);
  EXPECT_LT(std::abs(r.mean.x), 0.1) << "mean residual " << r.mean << " over " << r.n;
  EXPECT_LT(std::abs(r.mean.y), 0.1) << "mean residual " << r.mean << " over " << r.n;
}

int64_t PeakRssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stoll(line.substr(6));
  }
  return -1;
}

// Issue 12: a 4096x4096 textured frame peaked at 3.9 GB in SIFT. Frames above the working side
// are extracted downscaled, and the results are in the frame's own pixels: exactly the
// keypoints of the downscaled frame, mapped back through the pixel centres.
TEST(KeypointGeometryTest, LargeFramesAreExtractedAtTheWorkingSideInFramePixels) {
  const cv::Mat frame = Texture(3200, 2400, 8);
  FeatureOptions o;
  ASSERT_EQ(o.max_working_side_px, 1600);  // the documented default
  o.max_features = 0;
  std::ofstream("/proc/self/clear_refs") << "5";
  const int64_t before_kb = PeakRssKb();
  StatusOr<FeatureSet> big = ExtractFeatures(frame, o);
  const int64_t growth_mb = (PeakRssKb() - before_kb) / 1024;
  ASSERT_OK(big);
  std::printf("3200x2400 frame: %d keypoints, peak RSS growth %lld MB\n", big->size(),
              static_cast<long long>(growth_mb));
  EXPECT_LT(growth_mb, 600);  // at full size SIFT needs ~1.9 GB here
  EXPECT_EQ(big->image_width, 3200);
  EXPECT_EQ(big->image_height, 2400);
  cv::Mat gray = frame, half;
  if (frame.channels() == 3) cv::cvtColor(frame, gray, cv::COLOR_BGR2GRAY);
  cv::resize(gray, half, cv::Size(1600, 1200), 0, 0, cv::INTER_AREA);
  o.max_working_side_px = 0;
  StatusOr<FeatureSet> small = ExtractFeatures(half, o);
  ASSERT_OK(small);
  ASSERT_EQ(big->size(), small->size());
  ASSERT_GT(big->size(), 1000);
  for (int i = 0; i < big->size(); ++i) {
    EXPECT_NEAR(big->points[i].x, (small->points[i].x + 0.5) * 2.0 - 0.5, 1e-9);
    EXPECT_NEAR(big->points[i].y, (small->points[i].y + 0.5) * 2.0 - 0.5, 1e-9);
    EXPECT_FLOAT_EQ(big->scales[i], small->scales[i] * 2.f);
  }
  EXPECT_EQ(cv::norm(big->descriptors, small->descriptors, cv::NORM_L1), 0.0);
}

TEST(ExtractFeaturesTest, TheDefaultsCapKeypointsPerFrameKeepingTheStrongest) {
  FeatureOptions o;
  EXPECT_EQ(o.max_features, 8000);  // documented in features.h and core/engine/options.cc
  EXPECT_EQ(o.max_view_keypoints, 4000);
  const cv::Mat frame = Texture(800, 600, 9);
  o.max_features = 1000;
  StatusOr<FeatureSet> capped = ExtractFeatures(frame, o);
  o.max_features = 0;
  StatusOr<FeatureSet> all = ExtractFeatures(frame, o);
  ASSERT_OK(capped);
  ASSERT_OK(all);
  ASSERT_GT(all->size(), 1500) << "the test frame must exceed the cap";
  EXPECT_LE(capped->size(), 1000 + 10);  // OpenCV keeps ties at the cut
  EXPECT_GE(capped->size(), 1000);
  std::vector<float> r = all->responses;
  std::sort(r.begin(), r.end(), std::greater<float>());
  const float cut = r[999];
  for (float v : capped->responses) EXPECT_GE(v, cut);
}

TEST(KeypointsInPolygonTest, AtMostMaxViewKeypointsTheStrongestInIndexOrder) {
  FeatureSet f;
  for (int i = 0; i < 100; ++i) {
    f.points.emplace_back(1 + i % 10, 1 + i / 10);
    f.responses.push_back(static_cast<float>((i * 37) % 100));
  }
  f.scales.assign(f.points.size(), 2.f);
  f.descriptors = cv::Mat(100, kDescriptorSize, CV_8U, cv::Scalar(1));
  const Polygon square = {{0, 0}, {20, 0}, {20, 20}, {0, 20}};
  EXPECT_EQ(KeypointsInPolygon(f, square).size(), 100u);  // 0 = no cap
  f.max_view_keypoints = 10;
  const std::vector<int> kept = KeypointsInPolygon(f, square);
  ASSERT_EQ(kept.size(), 10u);
  EXPECT_TRUE(std::is_sorted(kept.begin(), kept.end()));
  for (int i : kept) EXPECT_GE(f.responses[static_cast<size_t>(i)], 90.f);
  // ExtractFeatures carries the cap, and SelectFeatures the responses.
  FeatureOptions o;
  o.max_view_keypoints = 25;
  StatusOr<FeatureSet> e = ExtractFeatures(Texture(), o);
  ASSERT_OK(e);
  ASSERT_GT(e->size(), 100);
  const std::vector<int> in = KeypointsInPolygon(*e, {{0, 0}, {400, 0}, {400, 300}, {0, 300}});
  EXPECT_EQ(in.size(), 25u);
  EXPECT_EQ(SelectFeatures(*e, in).responses.size(), 25u);
}

TEST(KeypointsInPolygonTest, StrictlyInsideOnly) {
  FeatureSet f;
  f.points = {{5, 5}, {15, 5}, {5, 15}, {0.5, 0.5}, {9.99, 9.99}, {-1, 5}};
  f.scales.assign(f.points.size(), 2.f);
  f.descriptors = cv::Mat(static_cast<int>(f.points.size()), kDescriptorSize, CV_8U);
  for (int r = 0; r < f.descriptors.rows; ++r) f.descriptors.row(r).setTo(r + 1);
  const Polygon square = {{0, 0}, {10, 0}, {10, 10}, {0, 10}};
  EXPECT_EQ(KeypointsInPolygon(f, square), (std::vector<int>{0, 3, 4}));
  EXPECT_TRUE(KeypointsInPolygon(f, {{0, 0}, {1, 1}}).empty());
  // A concave gesture excludes its notch.
  const Polygon l = {{0, 0}, {20, 0}, {20, 10}, {10, 10}, {10, 20}, {0, 20}};
  EXPECT_EQ(KeypointsInPolygon(f, l), (std::vector<int>{0, 1, 2, 3, 4}));
}

TEST(KeypointsInPolygonTest, SelectFeaturesKeepsOrderAndRows) {
  FeatureSet f;
  f.points = {{1, 1}, {2, 2}, {3, 3}};
  f.scales = {1.f, 2.f, 3.f};
  f.image_width = 10;
  f.image_height = 20;
  f.descriptors = cv::Mat(3, kDescriptorSize, CV_8U);
  for (int r = 0; r < 3; ++r) f.descriptors.row(r).setTo(10 * (r + 1));
  const FeatureSet s = SelectFeatures(f, {2, 0});
  ASSERT_EQ(s.size(), 2);
  EXPECT_EQ(s.points[0], cv::Point2d(3, 3));
  EXPECT_EQ(s.points[1], cv::Point2d(1, 1));
  EXPECT_EQ(s.scales, (std::vector<float>{3.f, 1.f}));
  EXPECT_EQ(s.descriptors.at<uint8_t>(0, 5), 30);
  EXPECT_EQ(s.descriptors.at<uint8_t>(1, 127), 10);
  EXPECT_EQ(s.image_width, 10);
  EXPECT_EQ(s.image_height, 20);
  EXPECT_EQ(SelectFeatures(f, {}).size(), 0);
}

TEST(SeenAtTheSamePlaceTest, NeedsTheSamePlaceSizeAndDescriptor) {
  FeatureSet earlier;
  earlier.points = {{10, 10}};
  earlier.scales = {4.f};
  earlier.descriptors = cv::Mat(1, kDescriptorSize, CV_8U, cv::Scalar(0));
  for (int k = 0; k < kDescriptorSize; k += 2) earlier.descriptors.at<uint8_t>(0, k) = 100;
  FeatureSet now;
  // 0: same; 1: 2 px away; 2: twice the size; 3: another descriptor; 4: 1 px away, same.
  now.points = {{10, 10}, {12, 10}, {10, 10}, {10, 10}, {10.6, 10.8}};
  now.scales = {4.f, 4.f, 8.f, 4.f, 4.5f};
  now.descriptors = cv::Mat(5, kDescriptorSize, CV_8U, cv::Scalar(0));
  for (int r = 0; r < 5; ++r) earlier.descriptors.row(0).copyTo(now.descriptors.row(r));
  for (int k = 0; k < kDescriptorSize; k += 2) now.descriptors.at<uint8_t>(3, k + 1) = 100;
  EXPECT_EQ(SeenAtTheSamePlace(now, {0, 1, 2, 3, 4}, earlier, 1.5),
            (std::vector<bool>{true, false, false, false, true}));
  EXPECT_EQ(SeenAtTheSamePlace(now, {1, 4}, earlier, 2.5), (std::vector<bool>{true, true}));
  EXPECT_EQ(SeenAtTheSamePlace(now, {0}, FeatureSet(), 1.5), (std::vector<bool>{false}));
}

TEST(SeenAtTheSamePlaceTest, SeparatesAStaticCamerasSceneFromAnObjectThatMoved) {
  // One static scene, an object pasted at x = 40 in the earlier frame and at x = 300 now. The
  // keypoints of the now-frame's region around the object at 300 (object plus scene around it)
  // that the earlier frame shows at the same place are the scene's.
  const cv::Mat scene = testing::MakeClutter(640, 360, 5);
  const cv::Mat object = testing::MakeTexture(160, 160, 7);
  auto frame_with_object_at = [&](int x) {
    cv::Mat f = scene.clone();
    object.copyTo(f(cv::Rect(x, 100, 160, 160)));
    return f;
  };
  StatusOr<FeatureSet> earlier = ExtractFeatures(frame_with_object_at(40), FeatureOptions());
  StatusOr<FeatureSet> now = ExtractFeatures(frame_with_object_at(300), FeatureOptions());
  ASSERT_OK(earlier);
  ASSERT_OK(now);
  const Polygon region = {{260, 60}, {500, 60}, {500, 300}, {260, 300}};  // object + a margin
  const std::vector<int> inside = KeypointsInPolygon(*now, region);
  const std::vector<bool> seen = SeenAtTheSamePlace(*now, inside, *earlier, 1.5);
  int object_seen = 0, object_total = 0, scene_seen = 0, scene_total = 0;
  for (size_t i = 0; i < inside.size(); ++i) {
    const cv::Point2d& p = now->points[static_cast<size_t>(inside[i])];
    const bool on_object = p.x > 308 && p.x < 452 && p.y > 108 && p.y < 252;
    const bool on_scene = p.x < 280 || p.x > 480 || p.y < 80 || p.y > 280;  // clear of the edge
    if (on_object) {
      ++object_total;
      object_seen += seen[i] ? 1 : 0;
    } else if (on_scene) {
      ++scene_total;
      scene_seen += seen[i] ? 1 : 0;
    }
  }
  ASSERT_GT(object_total, 50);
  ASSERT_GT(scene_total, 50);
  EXPECT_EQ(object_seen, 0) << "of " << object_total;
  EXPECT_GT(scene_seen, 0.9 * scene_total) << scene_seen << " of " << scene_total;
  // The same frame taken again shows every keypoint at its place; a shifted camera none.
  const std::vector<bool> itself = SeenAtTheSamePlace(*now, inside, *now, 1.5);
  EXPECT_EQ(std::count(itself.begin(), itself.end(), true), static_cast<long>(inside.size()));
  cv::Mat moved;
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 7, 0, 1, 5);
  cv::warpAffine(frame_with_object_at(40), moved, shift, scene.size(), cv::INTER_LINEAR,
                 cv::BORDER_REFLECT);
  StatusOr<FeatureSet> shifted = ExtractFeatures(moved, FeatureOptions());
  ASSERT_OK(shifted);
  const std::vector<bool> after_shift = SeenAtTheSamePlace(*now, inside, *shifted, 1.5);
  EXPECT_LT(std::count(after_shift.begin(), after_shift.end(), true),
            static_cast<long>(inside.size() / 50));
}

TEST(KeypointsInPolygonTest, TeachGestureCollectsTheTexturesKeypoints) {
  // Geometry of the selection on a real frame: every selected keypoint lies inside the gesture,
  // and keypoints far inside it are all selected.
  const cv::Mat texture = testing::MakeTexture(600, 450, 1);
  const testing::TeachFrame tf =
      testing::MakeTeachFrame(texture, testing::DefaultGesture(600, 450), {});
  StatusOr<FeatureSet> f = ExtractFeatures(tf.image, {});
  ASSERT_OK(f);
  const std::vector<int> inside = KeypointsInPolygon(*f, tf.gesture_teach);
  EXPECT_GT(inside.size(), 150u);
  std::vector<cv::Point> contour;
  for (const auto& p : tf.gesture_teach) contour.emplace_back(cvRound(p.x * 16), cvRound(p.y * 16));
  for (int i = 0; i < f->size(); ++i) {
    const double d = cv::pointPolygonTest(contour, cv::Point2f(static_cast<float>(f->points[i].x * 16),
                                                               static_cast<float>(f->points[i].y * 16)),
                                          true) / 16.0;
    const bool selected = std::find(inside.begin(), inside.end(), i) != inside.end();
    if (d > 0.5) {
      EXPECT_TRUE(selected) << f->points[i];
    } else if (d < -0.5) {
      EXPECT_FALSE(selected) << f->points[i];
    }
  }
}

TEST(NormalizeDescriptorsTest, UnitRowsAndZeroRows) {
  cv::Mat d(3, kDescriptorSize, CV_8U, cv::Scalar(0));
  d.row(0).setTo(3);
  d.at<uint8_t>(1, 7) = 200;
  const cv::Mat n = NormalizeDescriptors(d);
  ASSERT_EQ(n.type(), CV_32F);
  ASSERT_EQ(n.rows, 3);
  EXPECT_NEAR(cv::norm(n.row(0)), 1.0, 1e-6);
  EXPECT_NEAR(n.at<float>(0, 0), 1.0 / std::sqrt(128.0), 1e-6);
  EXPECT_NEAR(n.at<float>(1, 7), 1.0, 1e-6);
  EXPECT_EQ(cv::norm(n.row(2)), 0.0);
  EXPECT_EQ(NormalizeDescriptors(cv::Mat(0, kDescriptorSize, CV_8U)).rows, 0);
}

TEST(DecodeImageTest, PngAndJpegRoundTrip) {
  const cv::Mat t = Texture(120, 90);
  std::vector<uint8_t> png, jpg;
  ASSERT_TRUE(cv::imencode(".png", t, png));
  ASSERT_TRUE(cv::imencode(".jpg", t, jpg));
  StatusOr<cv::Mat> a = DecodeImage(std::string(png.begin(), png.end()));
  ASSERT_OK(a);
  EXPECT_EQ(cv::norm(*a, t, cv::NORM_INF), 0.0);
  StatusOr<cv::Mat> b = DecodeImage(std::string(jpg.begin(), jpg.end()));
  ASSERT_OK(b);
  EXPECT_EQ(b->size(), t.size());
}

TEST(DecodeImageTest, UndecodableBytesAreInvalidArgument) {
  EXPECT_THAT(DecodeImage("this is not an image, just some bytes"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("decode")));
  std::string junk(4096, '\0');
  for (size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<char>((i * 2654435761u) >> 13);
  EXPECT_THAT(DecodeImage(junk), StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("decode")));
}

TEST(DecodeImageTest, TruncatedPngIsInvalidArgument) {
  std::vector<uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", Texture(120, 90), png));
  EXPECT_THAT(DecodeImage(std::string(png.begin(), png.begin() + 60)),
              StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("decode")));
}

TEST(DecodeImageTest, EmptyBytesAreInvalidArgument) {
  EXPECT_THAT(DecodeImage(""), StatusIs(StatusCode::kInvalidArgument, HasSubstrNoCase("empty")));
}

TEST(FeatureOptionsTest, CheckNamesTheFieldAndTheValue) {
  EXPECT_OK(FeatureOptions().Check());
  FeatureOptions o;
  o.max_features = -5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("max_features"), HasSubstr("-5"))));
  o = FeatureOptions();
  o.contrast_threshold = 0;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("contrast_threshold"), HasSubstr("0"))));
  o = FeatureOptions();
  o.octave_layers = 0;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument, HasSubstr("octave_layers")));
  o = FeatureOptions();
  o.sigma = -1.5;
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("sigma"), HasSubstr("-1.5"))));
}

}  // namespace
}  // namespace reacq
