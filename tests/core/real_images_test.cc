// Real images: the Oxford affine-covariant sequences (graf: viewpoint change on a planar wall;
// boat: zoom + rotation), whose ground truth is exact (the teach rectangle mapped by the
// published homographies). Teach on frame 1 from teach.txt, detect on frames 2-4 in order, and
// compare the reconstituted gesture with groundtruth_polygon.txt: the mean corner error of each
// frame must be below 2 px. Skips with a message when the shared data is absent.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/engine/reacquirer.h"
#include "tests/testlib/status_matchers.h"
#include "tests/testlib/synthetic_scene.h"

namespace reacq {
namespace {

using ::reacq::testing::CornerErrors;
using ::reacq::testing::MeanCornerError;

constexpr double kMaxMeanCornerErrorPx = 2.0;

bool Exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

std::string SequenceDir(const std::string& name) {
  return std::string(REACQ_DATA_DIR) + "/sequences/" + name;
}

std::vector<std::string> ReadLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

Polygon ParsePolygon(std::istringstream& in) {
  Polygon p;
  double x, y;
  while (in >> x >> y) p.emplace_back(x, y);
  return p;
}

std::string FramePath(const std::string& dir, int frame) {
  std::ostringstream s;
  s << dir << "/frames/" << std::setw(6) << std::setfill('0') << frame << ".jpg";
  return s.str();
}

class OxfordTest : public ::testing::TestWithParam<std::string> {};

TEST_P(OxfordTest, ReconstitutedGestureWithinTwoPixels) {
  const std::string dir = SequenceDir(GetParam());
  if (!Exists(dir + "/teach.txt")) {
    GTEST_SKIP() << "real data not found: " << dir
                 << " is absent (set -DREACQ_DATA_DIR=... to the shared data folder)";
  }
  const std::vector<std::string> teach_lines = ReadLines(dir + "/teach.txt");
  ASSERT_FALSE(teach_lines.empty());
  std::istringstream teach_in(teach_lines[0]);
  int teach_frame = 0;
  ASSERT_TRUE(teach_in >> teach_frame);
  ASSERT_EQ(teach_frame, 1);
  const Polygon gesture = ParsePolygon(teach_in);
  ASSERT_GE(gesture.size(), 3u);
  const std::vector<std::string> truth_lines = ReadLines(dir + "/groundtruth_polygon.txt");
  ASSERT_GE(truth_lines.size(), 4u);

  StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(EngineOptions::Defaults());
  ASSERT_OK(engine);
  Frame teach;
  teach.image = cv::imread(FramePath(dir, teach_frame), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(teach.image.empty()) << FramePath(dir, teach_frame);
  StatusOr<TeachResult> t = (*engine)->Teach(teach, gesture, GetParam());
  ASSERT_OK(t);
  std::cout << "[oxford] " << GetParam() << ": taught " << t->num_keypoints
            << " keypoints on frame 1\n";

  for (int k = 2; k <= 4; ++k) {
    SCOPED_TRACE(GetParam() + " frame " + std::to_string(k));
    std::istringstream truth_in(truth_lines[k - 1]);
    const Polygon truth = ParsePolygon(truth_in);
    ASSERT_EQ(truth.size(), gesture.size());
    Frame f;
    f.image = cv::imread(FramePath(dir, k), cv::IMREAD_UNCHANGED);
    f.timestamp_ns = k;
    ASSERT_FALSE(f.image.empty()) << FramePath(dir, k);
    StatusOr<DetectResult> r = (*engine)->Detect(f);
    ASSERT_OK(r);
    if (r->detections.empty()) {
      std::cout << "[oxford] " << GetParam() << " frame " << k << ": not detected\n";
      ADD_FAILURE() << "not detected";
      continue;
    }
    ASSERT_EQ(r->detections.size(), 1u);
    const Detection& d = r->detections[0];
    const std::vector<double> errors = CornerErrors(d.polygon, truth);
    const double mean = MeanCornerError(d.polygon, truth);
    std::cout << "[oxford] " << GetParam() << " frame " << k << ": corner errors px";
    std::cout << std::fixed << std::setprecision(2);
    for (double e : errors) std::cout << " " << e;
    std::cout << ", mean " << mean << " (confidence " << d.confidence << ", " << d.num_inliers
              << " inliers, view " << d.view_index << (r->views_added.empty() ? "" : ", view added")
              << ")\n";
    std::cout.unsetf(std::ios::floatfield);
    EXPECT_LT(mean, kMaxMeanCornerErrorPx) << testing::ToString(d.polygon) << " vs "
                                           << testing::ToString(truth);
  }
}

INSTANTIATE_TEST_SUITE_P(Sequences, OxfordTest, ::testing::Values("oxford_graf", "oxford_boat"));

// Look-alikes (issue 11): the same bottle of otb_liquor taught twice, from frames 1 and 31, as two
// objects. On the frames that follow (one camera, every 4th frame) the region is claimed by both;
// the ids reported there must not swap from frame to frame. `margin`: the rule that the object
// reported at a place keeps it (ReasoningOptions::incumbent_margin; 1 = off).
int LookAlikeSwaps(double margin, int* reported) {
  const std::string dir = SequenceDir("otb_liquor");
  const std::vector<std::string> truth = ReadLines(dir + "/groundtruth.txt");
  auto box = [&](int frame) {
    double x, y, w, h;
    char c;
    std::istringstream in(truth[frame - 1]);
    in >> x >> c >> y >> c >> w >> c >> h;
    return Polygon{{x, y}, {x + w, y}, {x + w, y + h}, {x, y + h}};
  };
  EngineOptions options = EngineOptions::Defaults();
  options.reasoning.incumbent_margin = margin;
  auto engine = Reacquirer::Create(options);
  EXPECT_TRUE(engine.ok());
  for (const auto& [frame, name] : {std::pair<int, const char*>{1, "bottle a"}, {31, "bottle b"}}) {
    Frame f;
    f.image = cv::imread(FramePath(dir, frame), cv::IMREAD_COLOR);
    f.camera_id = "teach";
    f.timestamp_ns = frame * 33'000'000LL;
    EXPECT_TRUE((*engine)->Teach(f, box(frame), name).ok()) << name;
  }
  // A swap: the ids reported at the bottle's place on a frame share none with the previous
  // frame's (both twins reported together, as two confident claims, is not a swap).
  int swaps = 0;
  std::vector<int64_t> last;
  *reported = 0;
  for (int frame = 41; frame <= 281; frame += 4) {
    Frame f;
    f.image = cv::imread(FramePath(dir, frame), cv::IMREAD_COLOR);
    f.camera_id = "cam";
    f.timestamp_ns = frame * 33'000'000LL;
    auto result = (*engine)->Detect(f);
    EXPECT_TRUE(result.ok());
    std::vector<int64_t> ids;
    for (const Detection& d : result->detections) {
      if (HullIoU(d.polygon, box(frame)) >= 0.5) ids.push_back(d.object_id);
    }
    if (ids.empty()) continue;
    ++*reported;
    bool shared = last.empty();
    for (int64_t id : ids) shared |= std::find(last.begin(), last.end(), id) != last.end();
    if (!shared) ++swaps;
    last = ids;
  }
  return swaps;
}

TEST(LookAlikeTest, TwoCopiesOfOneObjectDoNotSwapIdsFromFrameToFrame) {
  if (!Exists(SequenceDir("otb_liquor") + "/teach.txt")) {
    GTEST_SKIP() << "real data not found: " << SequenceDir("otb_liquor");
  }
  // Measured: 0 swaps in 61 frames, the twins being reported together (both above
  // high_confidence) on every frame; with incumbent_margin 1 also 0 here, so the incumbent rule
  // itself is shown by reasoning_test (TheIncumbentKeepsItsPlaceUnlessClearlyBeaten). This test
  // fails when the engine lets the twins alternate.
  int reported = 0;
  const int swaps = LookAlikeSwaps(ReasoningOptions().incumbent_margin, &reported);
  std::cout << "[look-alike] swaps " << swaps << " in " << reported << " reported frames\n";
  EXPECT_GE(reported, 30);  // the bottle is found on most of the 61 frames
  EXPECT_EQ(swaps, 0);
}

}  // namespace
}  // namespace reacq
