#include "tests/eval/flags.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace reacq::eval {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

StatusOr<EvalConfig> Parse(std::vector<std::string> args) {
  args.insert(args.begin(), "reacq-eval");
  return ParseFlags(args);
}

TEST(FlagsTest, DefaultsAreReacqEveryFrame) {
  auto c = Parse({"seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->methods.size(), 1u);
  EXPECT_EQ(c->methods[0].kind, "reacq");
  EXPECT_TRUE(c->methods[0].engine.augmentation.enabled);
  EXPECT_EQ(c->strides, std::vector<int>{1});
  EXPECT_EQ(c->sequence_dirs, std::vector<std::string>{"seq"});
  EXPECT_EQ(RunDir(*c, "reacq", 1), "results");
}

TEST(FlagsTest, RobustnessProtocols) {
  auto c = Parse({"--tre", "3", "--reverse", "--sre", "seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->tre, 3);
  EXPECT_TRUE(c->reverse);
  EXPECT_TRUE(c->sre);
  auto d = Parse({"seq"});
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->tre, 1);
  EXPECT_FALSE(d->reverse || d->sre);
  EXPECT_TRUE(d->scales.empty());
  auto scaled = Parse({"--scale", "0.5,0.7", "seq"});
  ASSERT_TRUE(scaled.ok()) << scaled.status().ToString();
  EXPECT_EQ(scaled->scales, (std::vector<double>{0.5, 0.7}));
  EXPECT_EQ(Parse({"--scale", "0", "seq"}).status().code(), StatusCode::kInvalidArgument);
  auto bad = Parse({"--tre", "0", "seq"});
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("--tre"));
}

TEST(FlagsTest, EngineOptionsWithUnderscoresDashesAndEquals) {
  auto c = Parse({"--s_min", "0.85", "--t-d=7.5", "--N", "300", "a", "b"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  const EngineOptions& o = c->methods[0].engine;
  EXPECT_DOUBLE_EQ(o.matching.min_similarity, 0.85);
  EXPECT_DOUBLE_EQ(o.ransac.inlier_threshold_px, 7.5);
  EXPECT_EQ(o.ransac.num_iterations, 300);
  EXPECT_EQ(c->sequence_dirs.size(), 2u);
}

TEST(FlagsTest, PresetAppliesBeforeTheOptionsWhateverTheOrder) {
  auto c = Parse({"--s_min", "0.8", "--preset", "paper", "seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_DOUBLE_EQ(c->methods[0].engine.matching.min_similarity, 0.8);
  EXPECT_THAT(Parse({"--preset", "fast", "seq"}).status().message(), HasSubstr("--preset fast"));
}

TEST(FlagsTest, MethodListsStridesAndOutputLayout) {
  auto c = Parse(
      {"--method", "reacq,single-view,sv-sift,oracle", "--stride", "1,10,1", "--out", "o", "seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->methods.size(), 4u);
  EXPECT_TRUE(c->methods[0].engine.augmentation.enabled);
  EXPECT_FALSE(c->methods[1].engine.augmentation.enabled);  // single-view
  EXPECT_EQ(c->strides, (std::vector<int>{1, 10}));
  EXPECT_EQ(RunDir(*c, "single-view", 10), "o/single-view/stride10");
}

TEST(FlagsTest, SingleViewStaysSingleEvenWhenAugmentationIsAskedFor) {
  auto c = Parse({"--augmentation", "true", "--method", "single-view", "seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_FALSE(c->methods[0].engine.augmentation.enabled);
}

TEST(FlagsTest, PerMethodOverridesMakeVariants) {
  auto c = Parse({"--t_d", "9", "--method", "reacq,reacq+s_min=0.8+preset=paper", "seq"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->methods.size(), 2u);
  EXPECT_EQ(c->methods[1].label, "reacq+s_min=0.8+preset=paper");
  EXPECT_DOUBLE_EQ(c->methods[1].engine.matching.min_similarity, 0.8);
  EXPECT_DOUBLE_EQ(c->methods[1].engine.ransac.inlier_threshold_px, 9);  // global flag too
  EXPECT_DOUBLE_EQ(c->methods[0].engine.ransac.inlier_threshold_px, 9);
}

TEST(FlagsTest, BadInputsAreNamed) {
  EXPECT_THAT(Parse({"--method", "siftx", "seq"}).status().message(),
              HasSubstr("unknown method 'siftx'"));
  EXPECT_THAT(Parse({"--method", "reacq,reacq", "seq"}).status().message(),
              HasSubstr("given twice"));
  EXPECT_THAT(Parse({"--stride", "1,0", "seq"}).status().message(), HasSubstr("'0' is not"));
  EXPECT_THAT(Parse({"--s_mni", "0.8", "seq"}).status().message(),
              HasSubstr("did you mean --s_min"));
  EXPECT_THAT(Parse({"--s_min", "high", "seq"}).status().message(), HasSubstr("high"));
  EXPECT_THAT(Parse({"--s_min", "1.5", "seq"}).status().message(), HasSubstr("1.5"));
  EXPECT_THAT(Parse({"--s_min"}).status().message(), HasSubstr("--s_min needs a value"));
  EXPECT_THAT(Parse({"--max-frames", "-3", "seq"}).status().message(), HasSubstr("--max-frames"));
  EXPECT_THAT(Parse({"--method", "csrt+s_min=0.8", "seq"}).status().message(),
              HasSubstr("engine options apply to reacq and single-view only"));
  EXPECT_THAT(Parse({}).status().message(), HasSubstr("no sequence given"));
}

TEST(FlagsTest, HelpListsEveryEngineOptionWithItsDefault) {
  auto c = Parse({"--help"});
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->help);
  const std::string help = HelpText();
  for (const OptionInfo& info : DescribeOptions()) {
    EXPECT_THAT(help, HasSubstr("--" + info.name + " ")) << info.name;
    EXPECT_THAT(help, HasSubstr("(default " + info.default_value)) << info.name;
  }
  for (const std::string& m : KnownMethods()) EXPECT_THAT(help, HasSubstr(m));
  EXPECT_THAT(help, HasSubstr("--preset"));
}

TEST(FlagsTest, SiteProtocolFlags) {
  auto c = Parse({"--site", "--distractors", "250", "--distractor-seed=7", "--distractor-pool",
                  "p1", "p2", "--out", "o", "s1", "s2"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_TRUE(c->site);
  EXPECT_EQ(c->distractors, 250);
  EXPECT_EQ(c->distractor_seed, 7u);
  EXPECT_EQ(c->distractor_pool, (std::vector<std::string>{"p1", "p2"}));
  EXPECT_EQ(c->sequence_dirs, (std::vector<std::string>{"s1", "s2"}));
  auto listed = Parse({"--site", "--distractor-pool=a,b", "s"});
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->distractor_pool, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(listed->distractors, 100);  // the default
  // One method at one stride, but --site adds <label>@site: each run in its own folder, or the
  // site run's CSVs would overwrite the one-object run's.
  EXPECT_EQ(RunDir(*listed, "reacq", 1), "results/reacq/stride1");
  EXPECT_EQ(RunDir(*listed, "reacq@site", 1), "results/reacq@site/stride1");
  EXPECT_THAT(Parse({"--distractors", "-1", "--site", "s"}).status().message(),
              AllOf(HasSubstr("--distractors"), HasSubstr("\"-1\"")));
  EXPECT_THAT(Parse({"--distractor-seed", "x", "--site", "s"}).status().message(),
              AllOf(HasSubstr("--distractor-seed"), HasSubstr("\"x\"")));
  EXPECT_THAT(Parse({"--distractor-pool", "p", "--out", "o", "s"}).status().message(),
              HasSubstr("add --site"));
  EXPECT_THAT(Parse({"--site=maybe", "s"}).status().message(), HasSubstr("--site"));
}

// The command line goes through the programs' one flags layer (core/common/flags.h, CLI11).
TEST(FlagsTest, SharesTheFlagsLayerConventions) {
  auto c = Parse({"--max_frames=20", "--jobs", "2", "--log-level", "error", "--", "--odd-dir"});
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->max_frames, 20);
  EXPECT_EQ(c->jobs, 2);
  EXPECT_EQ(c->log_level, "error");
  EXPECT_EQ(c->sequence_dirs, std::vector<std::string>{"--odd-dir"});  // after --: positional
  EXPECT_TRUE(Parse({"-h"})->help);
  EXPECT_THAT(Parse({"--jobs", "0", "s"}).status().message(),
              AllOf(HasSubstr("--jobs"), HasSubstr("1..256")));
  EXPECT_THAT(Parse({"--jobs", "2x", "s"}).status().message(), HasSubstr("\"2x\""));
  EXPECT_THAT(Parse({"--log-level", "loud", "s"}).status().message(), HasSubstr("loud"));
  EXPECT_THAT(Parse({"--mehtod", "reacq", "s"}).status().message(),
              AllOf(HasSubstr("unknown argument '--mehtod'"), HasSubstr("did you mean --method")));
  // An engine option given twice: the last value, as for every other flag.
  auto twice = Parse({"--s_min", "0.7", "--s-min=0.9", "s"});
  ASSERT_TRUE(twice.ok()) << twice.status().ToString();
  EXPECT_DOUBLE_EQ(twice->methods[0].engine.matching.min_similarity, 0.9);
}

}  // namespace
}  // namespace reacq::eval
