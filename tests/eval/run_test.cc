#include "tests/eval/run.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "tests/eval/eval_test_util.h"

namespace reacq::eval {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteSequence;

// A textured patch sliding right, absent on frame 6, coming back larger.
std::vector<cv::Rect> SlidingBoxes() {
  return {{60, 50, 160, 120}, {66, 52, 160, 120}, {72, 54, 160, 120}, {78, 56, 160, 120},
          {84, 58, 160, 120}, {0, 0, 0, 0},       {40, 30, 240, 180}, {50, 40, 240, 180}};
}

MethodSpec Spec(const std::string& kind) {
  MethodSpec spec;
  spec.kind = kind;
  spec.label = kind;
  spec.engine = EngineOptions::Defaults();
  if (kind == "single-view") spec.engine.augmentation.enabled = false;
  return spec;
}

class RunTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = tmp_.path() + "/slide";
    WriteSequence(dir_, SlidingBoxes(), cv::Size(400, 300));
    auto seq = LoadSequence(dir_);
    ASSERT_TRUE(seq.ok()) << seq.status().ToString();
    seq_ = *seq;
  }
  TempDir tmp_;
  std::string dir_;
  Sequence seq_;
};

TEST_F(RunTest, OracleScoresOneEverywhere) {
  int calls = 0;
  const SequenceRun run = RunSequence(seq_, Spec("oracle"), 1, 0, [&] { ++calls; });
  EXPECT_EQ(calls, 7);
  EXPECT_EQ(run.frames.size(), 7u);
  EXPECT_EQ(run.counts.truth, 6);
  EXPECT_EQ(run.counts.tp, 6);
  EXPECT_EQ(run.counts.fp, 0);
  EXPECT_EQ(run.counts.absent_frames, 1);
  EXPECT_EQ(run.counts.fp_on_absent, 0);
  const Rates r = ComputeRates(run.counts);
  EXPECT_DOUBLE_EQ(r.precision, 1.0);
  EXPECT_DOUBLE_EQ(r.recall, 1.0);
  EXPECT_DOUBLE_EQ(r.mean_iou, 1.0);
  EXPECT_EQ(run.counts.bin_truth[2], 4);  // scale 1
  EXPECT_EQ(run.counts.bin_truth[3], 2);  // scale 1.5
  EXPECT_EQ(run.frames[4].outcome, FrameOutcome::kCorrectReject);
}

TEST_F(RunTest, StrideAndMaxFramesSelectTheFrames) {
  const SequenceRun run = RunSequence(seq_, Spec("oracle"), 3, 0);
  ASSERT_EQ(run.frames.size(), 2u);
  EXPECT_EQ(run.frames[0].frame, 4);
  EXPECT_EQ(run.frames[1].frame, 7);
  EXPECT_EQ(RunSequence(seq_, Spec("oracle"), 1, 4).frames.size(), 3u);
}

TEST_F(RunTest, SvSiftFindsTheTexturedPatch) {
  const SequenceRun run = RunSequence(seq_, Spec("sv-sift"), 1, 0);
  EXPECT_TRUE(run.teach_error.empty()) << run.teach_error;
  EXPECT_GE(run.counts.tp, 5);
  EXPECT_EQ(run.counts.fp_on_absent, 0);
  EXPECT_EQ(run.views_after_teach, -1);
}

TEST_F(RunTest, TheEngineFindsTheTexturedPatchThroughThePublicApi) {
  const SequenceRun run = RunSequence(seq_, Spec("reacq"), 1, 0);
  EXPECT_TRUE(run.teach_error.empty()) << run.teach_error;
  EXPECT_EQ(run.detect_errors, 0);
  EXPECT_GE(run.counts.tp, 5);
  EXPECT_EQ(run.counts.fp_on_absent, 0);
  EXPECT_GE(run.views_after_teach, 1);
  for (const FrameRecord& f : run.frames) EXPECT_GE(f.num_views, 1);
}

// Regression: TrackerTLD draws its classifiers with the global rand(), so a run depended on the
// runs done before in the process (shown on tld_car from its second frame; on the synthetic
// sequence TLD happens not to depend on it).
TEST_F(RunTest, ARunDoesNotDependOnWhatRanBeforeInItsThread) {
  Sequence seq = seq_;
  auto real = LoadSequence(std::string(REACQ_DATA_DIR) + "/sequences/tld_car");
  if (real.ok()) seq = *real;
  for (const std::string kind : {"tld", "sv-sift", "reacq"}) {
    if (!MethodUnavailableReason(kind).empty()) continue;
    const SequenceRun first = RunSequence(seq, Spec(kind), 1, 20);
    for (int i = 0; i < 1000; ++i) {
      cv::theRNG().next();
      (void)std::rand();
    }
    const SequenceRun second = RunSequence(seq, Spec(kind), 1, 20);
    ASSERT_EQ(first.frames.size(), second.frames.size());
    for (size_t f = 0; f < first.frames.size(); ++f) {
      ASSERT_EQ(first.frames[f].boxes.size(), second.frames[f].boxes.size()) << kind << " " << f;
      for (size_t d = 0; d < first.frames[f].boxes.size(); ++d) {
        EXPECT_EQ(first.frames[f].boxes[d].box.x, second.frames[f].boxes[d].box.x) << kind;
        EXPECT_EQ(first.frames[f].boxes[d].box.w, second.frames[f].boxes[d].box.w) << kind;
      }
    }
  }
}

TEST_F(RunTest, ATeachFailureIsReportedAndScoredAsNoDetections) {
  // A flat grey gesture has no keypoints.
  std::filesystem::path flat = tmp_.path() + "/flat";
  WriteSequence(flat.string(), SlidingBoxes(), cv::Size(400, 300));
  testing::WriteText(flat.string() + "/teach.txt", "1 300 5 390 5 390 40 300 40\n");
  auto seq = LoadSequence(flat.string());
  ASSERT_TRUE(seq.ok());
  const SequenceRun run = RunSequence(*seq, Spec("reacq"), 1, 0);
  EXPECT_FALSE(run.teach_error.empty());
  EXPECT_EQ(run.frames.size(), 7u);
  EXPECT_EQ(run.counts.tp + run.counts.fp, 0);
  EXPECT_EQ(run.counts.truth, 6);
}

TEST_F(RunTest, AnUnreadableFrameStopsTheRunAndIsNamed) {
  testing::WriteText(dir_ + "/frames/000004.jpg", "garbage");
  const SequenceRun run = RunSequence(seq_, Spec("oracle"), 1, 0);
  EXPECT_TRUE(run.aborted);
  ASSERT_EQ(run.errors.size(), 1u);
  EXPECT_THAT(run.errors[0], HasSubstr(dir_ + "/frames/000004.jpg"));
  EXPECT_EQ(run.frames.size(), 2u);
}

TEST_F(RunTest, DetectionsCsvHasTheSpecifiedHeaderAndRows) {
  const SequenceRun run = RunSequence(seq_, Spec("oracle"), 1, 0);
  const std::string path = tmp_.path() + "/out.csv";
  ASSERT_TRUE(WriteDetectionsCsv(run, path).ok());
  std::ifstream in(path);
  std::string header, first;
  std::getline(in, header);
  std::getline(in, first);
  EXPECT_EQ(header, "frame,object,confidence,x,y,w,h,polygon,source");
  // The oracle is no engine: its source column is empty.
  EXPECT_EQ(first,
            "2,slide,1,66.00,52.00,160.00,120.00,66.00 52.00 226.00 52.00 226.00 172.00 "
            "66.00 172.00,");
  int rows = 1;
  std::string line;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, 6);  // frame 6 is absent: no row
}

TEST_F(RunTest, FramesCsvHasOneRowPerEvaluatedFrame) {
  const SequenceRun run = RunSequence(seq_, Spec("oracle"), 1, 0);
  const std::string path = tmp_.path() + "/frames.csv";
  ASSERT_TRUE(WriteFramesCsv(run, seq_, path).ok());
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 8u);
  EXPECT_EQ(lines[0],
            "frame,truth_x,truth_y,truth_w,truth_h,outcome,detections,best_iou,confidence,views,ms,"
            "inliers,matches,view,features,extract_ms,match_ms,source,track_ms,views_added,guided,"
            "anisotropy,bridged,track_end,track_state");
  EXPECT_THAT(lines[1], ::testing::StartsWith("2,66.00,52.00,160.00,120.00,TP,1,1.0000,1,-1,"));
  EXPECT_THAT(lines[5], ::testing::StartsWith("6,,,,,absent,0,0.0000,,-1,"));
  EXPECT_THAT(lines[1], ::testing::EndsWith(",,,,,,,,,,,"));  // the oracle says nothing more
}

}  // namespace
}  // namespace reacq::eval
