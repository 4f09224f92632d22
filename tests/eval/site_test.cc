#include "tests/eval/site.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <opencv2/imgcodecs.hpp>

#include "tests/eval/eval_test_util.h"

namespace reacq::eval {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::TexturedImage;
using testing::WriteSequence;

std::vector<cv::Rect> Boxes() {
  return {{60, 50, 160, 120}, {66, 52, 160, 120}, {72, 54, 160, 120}, {0, 0, 0, 0},
          {40, 30, 200, 150}, {50, 40, 200, 150}};
}

MethodSpec Reacq() {
  MethodSpec spec;
  spec.kind = "reacq";
  spec.label = "reacq";
  spec.engine = EngineOptions::Defaults();
  spec.engine.track.enabled = false;  // every detection is a verified one
  return spec;
}

class SiteTest : public ::testing::Test {
 protected:
  Sequence Load(const std::string& name, unsigned seed) {
    const std::string dir = tmp_.path() + "/" + name;
    WriteSequence(dir, Boxes(), cv::Size(400, 300), seed);
    auto seq = LoadSequence(dir);
    EXPECT_TRUE(seq.ok()) << seq.status().ToString();
    return *seq;
  }
  std::string Pool(int images, unsigned seed) {
    const std::string dir = tmp_.path() + "/pool" + std::to_string(seed);
    std::filesystem::create_directories(dir);
    for (int i = 0; i < images; ++i) {
      cv::imwrite(dir + "/img" + std::to_string(i) + ".png",
                  TexturedImage(cv::Size(320, 240), seed * 100 + i));
    }
    return dir;
  }
  TempDir tmp_;
};

TEST_F(SiteTest, EachSequenceIsScoredOnItsOwnObjectAmongDistractors) {
  const std::vector<Sequence> seqs = {Load("a", 11), Load("b", 22)};
  SiteOptions options;
  options.distractors = 6;
  auto pool = ExpandDistractorPool({Pool(3, 5)}, seqs);
  ASSERT_TRUE(pool.ok()) << pool.status().ToString();
  EXPECT_EQ(pool->size(), 3u);
  options.pool_images = *pool;
  int frames = 0;
  const SiteRun site = RunSite(seqs, Reacq(), 1, 0, options, [&] { ++frames; });
  ASSERT_TRUE(site.error.empty()) << site.error;
  EXPECT_EQ(frames, 10);
  EXPECT_EQ(site.stats.sequence_objects, 2);
  EXPECT_EQ(site.stats.distractors, 6);
  EXPECT_EQ(site.stats.objects, 8);
  EXPECT_GE(site.stats.distractor_draws, 6);
  EXPECT_TRUE(site.stats.excluded_pool_images.empty());
  ASSERT_EQ(site.runs.size(), 2u);
  for (const SequenceRun& run : site.runs) {
    EXPECT_EQ(run.method, "reacq@site");
    EXPECT_TRUE(run.teach_error.empty()) << run.teach_error;
    EXPECT_EQ(run.counts.truth, 4);
    EXPECT_GE(run.counts.tp, 3) << run.sequence;
    EXPECT_EQ(run.counts.fp_on_absent, 0) << run.sequence;
    EXPECT_EQ(run.cross_detections, 0) << run.sequence;  // distinct textures: nothing else is there
  }
}

TEST_F(SiteTest, TheSameObjectTaughtTwiceIsACrossDetection) {
  // Two sequences of one texture: on each one's frames the other's object is really visible,
  // which is exactly what the counter must see (the exclusivity rule keeps one of the two).
  const std::vector<Sequence> seqs = {Load("a", 11), Load("twin", 11)};
  SiteOptions options;
  options.distractors = 0;
  MethodSpec spec = Reacq();
  // Twins above the high-confidence bar are both kept by the rule; without the bar the less
  // confident one is dropped, and that decision is counted.
  // (the synthetic twins match perfectly, confidence 1: alpha scales it below the bar).
  spec.engine.reasoning.high_confidence = 1.0;
  spec.engine.confidence.alpha = 0.002;
  const SiteRun site = RunSite(seqs, spec, 1, 0, options);
  ASSERT_TRUE(site.error.empty()) << site.error;
  ASSERT_EQ(site.runs.size(), 2u);
  int64_t cross = 0, own = 0, excl = 0;
  for (const SequenceRun& run : site.runs) {
    cross += run.cross_detections;
    own += run.counts.tp;
    excl += run.overlaps_resolved;
  }
  EXPECT_GE(cross, 3);
  EXPECT_GE(own + cross, 8);  // each frame with the object: one of the two twins
  EXPECT_GE(excl, 8);         // both matched the same region on each such frame: the rule chose
  // Every counted cross-detection is recorded, named, and written to <seq>.cross.csv with its
  // overlap with the sequence's own object (a twin in its place: high).
  for (size_t i = 0; i < site.runs.size(); ++i) {
    const SequenceRun& run = site.runs[i];
    int64_t recorded = 0;
    for (const FrameRecord& f : run.frames) {
      recorded += static_cast<int64_t>(f.cross.size());
      for (const MethodDetection& d : f.cross) {
        EXPECT_EQ(d.object, i == 0 ? "twin" : "a") << run.sequence << " frame " << f.frame;
      }
    }
    EXPECT_EQ(recorded, run.cross_detections) << run.sequence;
    const std::string path = (std::filesystem::temp_directory_path() /
                              ("reacq_site_test_" + run.sequence + ".cross.csv"))
                                 .string();
    ASSERT_TRUE(WriteCrossCsv(run, seqs[i], path).ok());
    std::ifstream in(path);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line,
              "frame,object,confidence,x,y,w,h,polygon,source,inliers,matches,view,truth_iou,"
              "guided,anisotropy,bridged");
    int64_t rows = 0;
    while (std::getline(in, line)) {
      ++rows;
      std::vector<std::string> fields;
      std::istringstream row(line);
      for (std::string field; std::getline(row, field, ',');) fields.push_back(field);
      if (line.back() == ',') fields.emplace_back();
      ASSERT_EQ(fields.size(), 16u) << line;
      const std::string& iou = fields[12];  // truth_iou
      if (!iou.empty()) {
        EXPECT_GT(std::stod(iou), 0.5) << line;  // the twin sits on the object
      }
    }
    EXPECT_EQ(rows, run.cross_detections) << run.sequence;
    std::filesystem::remove(path);
  }
}

TEST_F(SiteTest, TheDrawIsReproducibleFromItsSeed) {
  const std::vector<Sequence> seqs = {Load("a", 11)};
  SiteOptions options;
  options.distractors = 5;
  options.pool_images = *ExpandDistractorPool({Pool(4, 6)}, seqs);
  MethodSpec spec = Reacq();
  const SiteRun x = RunSite(seqs, spec, 2, 0, options);
  const SiteRun y = RunSite(seqs, spec, 2, 0, options);
  ASSERT_TRUE(x.error.empty()) << x.error;
  EXPECT_EQ(x.stats.distractor_draws, y.stats.distractor_draws);
  EXPECT_EQ(x.stats.keypoints_at_start, y.stats.keypoints_at_start);
  options.seed = 99;
  const SiteRun z = RunSite(seqs, spec, 2, 0, options);
  EXPECT_NE(x.stats.keypoints_at_start, z.stats.keypoints_at_start);
}

TEST_F(SiteTest, PoolImagesShowingAStreamedObjectAreLeftOut) {
  const std::vector<Sequence> seqs = {Load("a", 11)};
  const std::string pool = Pool(2, 7);
  // A pool image of the streamed scene itself.
  std::filesystem::copy_file(seqs[0].frame_paths[1], pool + "/same_scene.jpg");
  SiteOptions options;
  options.distractors = 2;
  options.pool_images = *ExpandDistractorPool({pool}, seqs);
  ASSERT_EQ(options.pool_images.size(), 3u);
  const SiteRun site = RunSite(seqs, Reacq(), 1, 0, options);
  ASSERT_TRUE(site.error.empty()) << site.error;
  ASSERT_EQ(site.stats.excluded_pool_images.size(), 1u);
  EXPECT_THAT(site.stats.excluded_pool_images[0], HasSubstr("same_scene.jpg"));
  EXPECT_EQ(site.stats.pool_images, 2);
}

TEST_F(SiteTest, PoolErrors) {
  const std::vector<Sequence> seqs = {Load("a", 11)};
  auto streamed = ExpandDistractorPool({seqs[0].dir}, seqs);
  ASSERT_FALSE(streamed.ok());
  EXPECT_THAT(streamed.status().message(), HasSubstr("also streamed"));
  auto missing = ExpandDistractorPool({tmp_.path() + "/nope"}, seqs);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  std::filesystem::create_directories(tmp_.path() + "/empty");
  EXPECT_FALSE(ExpandDistractorPool({tmp_.path() + "/empty"}, seqs).ok());
  // A pool too flat to cut from: a clear error, not a smaller database.
  const std::string flat = tmp_.path() + "/flat";
  std::filesystem::create_directories(flat);
  cv::imwrite(flat + "/grey.png", cv::Mat(200, 200, CV_8UC3, cv::Scalar::all(128)));
  SiteOptions options;
  options.distractors = 3;
  options.pool_images = *ExpandDistractorPool({flat}, seqs);
  const SiteRun site = RunSite(seqs, Reacq(), 1, 0, options);
  EXPECT_THAT(site.error, HasSubstr("only 0 of 3 distractors"));
}

}  // namespace
}  // namespace reacq::eval
