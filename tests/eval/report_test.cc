#include "tests/eval/report.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/eval/eval_test_util.h"
#include "tests/eval/summary.h"

namespace reacq::eval {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(Base64Test, KnownVectors) {
  auto b = [](const std::string& s) {
    return Base64(std::vector<unsigned char>(s.begin(), s.end()));
  };
  EXPECT_EQ(b(""), "");
  EXPECT_EQ(b("f"), "Zg==");
  EXPECT_EQ(b("fo"), "Zm8=");
  EXPECT_EQ(b("foo"), "Zm9v");
  EXPECT_EQ(b("foobar"), "Zm9vYmFy");
}

SequenceRun RunWithOutcomes(const std::vector<FrameOutcome>& outcomes) {
  SequenceRun run;
  for (size_t i = 0; i < outcomes.size(); ++i) {
    FrameRecord f;
    f.frame = static_cast<int>(i) + 2;
    f.outcome = outcomes[i];
    run.frames.push_back(f);
  }
  return run;
}

TEST(SelectStripFramesTest, MixesMissesAndFalsePositivesAmongHits) {
  std::vector<FrameOutcome> outcomes(100, FrameOutcome::kHit);
  outcomes[10] = outcomes[11] = outcomes[50] = FrameOutcome::kMiss;
  outcomes[70] = FrameOutcome::kWrongPlace;
  outcomes[80] = FrameOutcome::kFalseOnAbsent;
  outcomes[90] = FrameOutcome::kCorrectReject;
  const SequenceRun run = RunWithOutcomes(outcomes);
  const std::vector<size_t> chosen = SelectStripFrames(run, 8);
  ASSERT_EQ(chosen.size(), 8u);
  int misses = 0, falses = 0, rejects = 0;
  for (size_t i : chosen) {
    misses += outcomes[i] == FrameOutcome::kMiss;
    falses +=
        outcomes[i] == FrameOutcome::kWrongPlace || outcomes[i] == FrameOutcome::kFalseOnAbsent;
    rejects += outcomes[i] == FrameOutcome::kCorrectReject;
  }
  EXPECT_EQ(misses, 2);
  EXPECT_EQ(falses, 2);
  EXPECT_EQ(rejects, 1);
  EXPECT_TRUE(std::is_sorted(chosen.begin(), chosen.end()));
}

TEST(SelectStripFramesTest, ShortCategoriesGiveTheirSlotsAway) {
  const SequenceRun all_misses =
      RunWithOutcomes(std::vector<FrameOutcome>(20, FrameOutcome::kMiss));
  EXPECT_EQ(SelectStripFrames(all_misses, 6).size(), 6u);
  const SequenceRun few = RunWithOutcomes({FrameOutcome::kHit, FrameOutcome::kMiss});
  EXPECT_EQ(SelectStripFrames(few, 6).size(), 2u);
  EXPECT_TRUE(SelectStripFrames(few, 0).empty());
}

TEST(ReportTest, IsOneSelfContainedPage) {
  testing::TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  testing::WriteSequence(dir,
                         {{40, 30, 100, 80}, {44, 30, 100, 80}, {0, 0, 0, 0}, {30, 20, 160, 120}});
  auto seq = LoadSequence(dir);
  ASSERT_TRUE(seq.ok());
  auto config = ParseFlags({"reacq-eval", "--method", "oracle,sv-sift", "--stride", "1,2", dir});
  ASSERT_TRUE(config.ok()) << config.status().ToString();
  std::vector<SequenceRun> runs;
  for (const MethodSpec& m : config->methods) {
    for (int stride : config->strides) runs.push_back(RunSequence(*seq, m, stride, 0));
  }
  const std::vector<RunGroup> groups = GroupRuns(*config, runs);
  const std::string html = RenderReport(*config, groups, {*seq}, 1.0);
  EXPECT_THAT(html, HasSubstr("<!DOCTYPE html>"));
  EXPECT_THAT(html, HasSubstr("<style>"));
  EXPECT_THAT(html, HasSubstr("<svg"));
  EXPECT_THAT(html, HasSubstr("data:image/jpeg;base64,"));
  EXPECT_THAT(html, HasSubstr("Recall against scale change"));
  EXPECT_THAT(html, HasSubstr("Views in the model over time"));
  EXPECT_THAT(html, HasSubstr("toy"));
  // Nothing fetched from elsewhere.
  EXPECT_THAT(html, Not(HasSubstr("src=\"http")));
  EXPECT_THAT(html, Not(HasSubstr("<link")));
  EXPECT_THAT(html, Not(HasSubstr("<script")));
  EXPECT_TRUE(WriteReport(tmp.path() + "/report.html", *config, groups, {*seq}, 1.0).ok());
  EXPECT_FALSE(
      WriteReport(tmp.path() + "/no/such/dir/report.html", *config, groups, {*seq}, 1.0).ok());
}

TEST(SummaryTest, JsonHoldsEveryRunAndTheOverall) {
  testing::TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  testing::WriteSequence(dir,
                         {{40, 30, 100, 80}, {44, 30, 100, 80}, {0, 0, 0, 0}, {30, 20, 160, 120}});
  auto seq = LoadSequence(dir);
  ASSERT_TRUE(seq.ok());
  auto config = ParseFlags({"reacq-eval", "--method", "oracle", dir});
  ASSERT_TRUE(config.ok());
  std::vector<SequenceRun> runs = {RunSequence(*seq, config->methods[0], 1, 0)};
  const auto groups = GroupRuns(*config, runs);
  const nlohmann::json j = BuildSummary(*config, groups, 2.0);
  ASSERT_EQ(j["runs"].size(), 1u);
  const auto& s = j["runs"][0]["sequences"][0];
  EXPECT_EQ(s["sequence"], "toy");
  EXPECT_EQ(s["tp"], 2);
  EXPECT_EQ(s["truth"], 2);
  EXPECT_EQ(s["absent_frames"], 1);
  EXPECT_EQ(s["fp_on_absent"], 0);
  EXPECT_EQ(s["precision"], 1.0);
  EXPECT_EQ(s["recall_by_scale"].size(), 5u);
  EXPECT_EQ(j["runs"][0]["overall"]["recall"], 1.0);

  // Thresholds: met, missed, and about a run that did not happen.
  const std::string path = tmp.path() + "/thresholds.json";
  testing::WriteText(path, R"({"checks": [
      {"method": "oracle", "stride": 1, "sequence": "toy", "min_precision": 0.9, "min_recall": 0.9},
      {"method": "oracle", "stride": 1, "sequence": "overall", "min_f1": 0.99, "max_fp_on_absent": 0}]})");
  auto ok = CheckThresholds(j, path);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_TRUE(ok->passed);
  testing::WriteText(path, R"({"checks": [
      {"method": "oracle", "stride": 10, "sequence": "toy", "min_recall": 0.5}]})");
  auto missing = CheckThresholds(j, path);
  ASSERT_TRUE(missing.ok());
  EXPECT_FALSE(missing->passed);
  EXPECT_THAT(missing->lines[0], HasSubstr("not in this run"));
  testing::WriteText(path, "{not json");
  EXPECT_THAT(CheckThresholds(j, path).status().message(), HasSubstr("is not valid JSON"));
}

// ---- the robustness table -------------------------------------------------------------------

SequenceRun Scored(const std::string& name, int64_t truth, int64_t tp, int64_t fp) {
  SequenceRun run;
  run.sequence = name;
  run.method = "m";
  run.counts.frames = truth + 5;
  run.counts.truth = truth;
  run.counts.tp = tp;
  run.counts.fp = fp;
  return run;
}

TEST(RobustnessTest, MeansAndWorstPerProtocolAndSequence) {
  std::vector<SequenceRun> runs = {
      Scored("car", 10, 10, 0),       // F1 1
      Scored("car~f2", 10, 5, 0),     // F1 2/3
      Scored("car~b1", 10, 0, 0),     // F1 0
      Scored("car~sre-l", 10, 8, 2),  // P 0.8 R 0.8
      Scored("box", 4, 2, 2),         // P 0.5 R 0.5
  };
  SequenceRun empty = Scored("box~b1", 0, 0, 0);  // neither truth nor detection: left out
  empty.counts.frames = 3;
  runs.push_back(empty);
  RunGroup g;
  g.method = "m";
  g.stride = 10;
  for (const SequenceRun& r : runs) g.runs.push_back(&r);
  const std::vector<RobustnessRow> rows = Robustness({g});
  ASSERT_EQ(rows.size(), 2u);
  const RobustnessRow& car = rows[0];
  EXPECT_EQ(car.sequence, "car");
  EXPECT_EQ(car.stride, 10);
  EXPECT_EQ(car.forward.runs, 2);
  EXPECT_NEAR(car.forward.mean_f1, (1.0 + 2.0 / 3.0) / 2, 1e-9);
  EXPECT_EQ(car.backward.runs, 1);
  EXPECT_EQ(car.starts.runs, 3);
  EXPECT_NEAR(car.starts.mean_f1, (1.0 + 2.0 / 3.0 + 0.0) / 3, 1e-9);
  EXPECT_EQ(car.starts.worst, "b1");
  EXPECT_DOUBLE_EQ(car.starts.worst_f1, 0.0);
  // b1 has no detection: its precision counts as 1.
  EXPECT_NEAR(car.starts.mean_precision, 1.0, 1e-9);
  EXPECT_EQ(car.sre.runs, 1);
  EXPECT_NEAR(car.sre.mean_f1, 0.8, 1e-9);
  const RobustnessRow& box = rows[1];
  EXPECT_EQ(box.starts.runs, 1);
  EXPECT_EQ(box.starts.worst, "");
  EXPECT_EQ(box.backward.runs, 0);
  std::ostringstream table;
  PrintRobustnessTable({g}, table);
  EXPECT_THAT(table.str(), HasSubstr("MEAN"));
  EXPECT_THAT(table.str(), HasSubstr("b1"));
  const nlohmann::json j = RobustnessJson(rows);
  EXPECT_EQ(j[0]["starts"]["worst"], "b1");
  EXPECT_TRUE(j[1]["backward"].is_null());
}

}  // namespace
}  // namespace reacq::eval
