// core/engine/options: the composed options, presets, validation messages that name the field and
// the bad value, and setting/getting options by name.
#include "core/engine/options.h"

#include <cmath>
#include <fstream>
#include <regex>
#include <limits>
#include <set>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/common/numbers.h"
#include "core/engine/reacquirer.h"
#include "tests/testlib/status_matchers.h"

namespace reacq {
namespace {

using ::reacq::testing::HasSubstrNoCase;
using ::reacq::testing::StatusIs;
using ::testing::AllOf;
using ::testing::AnyOf;
using ::testing::HasSubstr;

TEST(PresetsTest, PaperIsTableTwo) {
  const EngineOptions o = EngineOptions::Paper();
  EXPECT_EQ(o.ransac.num_iterations, 600);
  EXPECT_DOUBLE_EQ(o.matching.min_similarity, 0.9);
  EXPECT_DOUBLE_EQ(o.ransac.inlier_threshold_px, 10.0);
  EXPECT_DOUBLE_EQ(o.confidence.t_c, 0.10);
  EXPECT_DOUBLE_EQ(o.reasoning.t_c_match, 0.10);
  EXPECT_DOUBLE_EQ(o.augmentation.h_min, 1.20);
  EXPECT_DOUBLE_EQ(o.augmentation.d_min_m, 0.50);
  EXPECT_DOUBLE_EQ(o.confidence.alpha, 1.0 / 12.0);
  EXPECT_EQ(o.ransac.seed, 0u);
  EXPECT_DOUBLE_EQ(o.matching.max_distance_ratio, 1.0);  // the paper has no ratio test
  EXPECT_TRUE(o.augmentation.enabled);
  EXPECT_OK(o.Check());
}

TEST(PresetsTest, DefaultsAreValid) { EXPECT_OK(EngineOptions::Defaults().Check()); }

TEST(PresetsTest, DepthRatioLimitIsTheDefaultPresetsOnly) {
  EXPECT_DOUBLE_EQ(EngineOptions::Paper().reasoning.sanity.max_depth_ratio, 0.0);
  EXPECT_DOUBLE_EQ(EngineOptions::Defaults().reasoning.sanity.max_depth_ratio, 2.5);
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "max_depth_ratio", "3"));
  EXPECT_DOUBLE_EQ(o.reasoning.sanity.max_depth_ratio, 3.0);
}

TEST(PresetsTest, PresetByName) {
  StatusOr<EngineOptions> paper = PresetOptions("paper");
  ASSERT_OK(paper);
  EXPECT_EQ(paper->ransac.num_iterations, 600);
  EXPECT_DOUBLE_EQ(paper->matching.min_similarity, 0.9);
  StatusOr<EngineOptions> def = PresetOptions("default");
  ASSERT_OK(def);
  EXPECT_EQ(*GetOption(*def, "s_min"), *GetOption(EngineOptions::Defaults(), "s_min"));
  EXPECT_THAT(PresetOptions("fastest"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("fastest")));
}

// ---- Check(): each bad value gives INVALID_ARGUMENT naming the field and the value.

struct BadOption {
  const char* label;
  void (*mutate)(EngineOptions*);
  const char* field;  // a name of the field that the message must contain
  const char* value;  // the bad value as the message must show it
};

class CheckMessageTest : public ::testing::TestWithParam<BadOption> {};

TEST_P(CheckMessageTest, NamesTheFieldAndTheBadValue) {
  EngineOptions o = EngineOptions::Defaults();
  GetParam().mutate(&o);
  const Status s = o.Check();
  EXPECT_THAT(s, StatusIs(StatusCode::kInvalidArgument,
                          AllOf(HasSubstr(GetParam().field), HasSubstr(GetParam().value))));
  // Create validates once, with the same message.
  StatusOr<std::unique_ptr<Reacquirer>> engine = Reacquirer::Create(o);
  EXPECT_THAT(engine, StatusIs(StatusCode::kInvalidArgument, HasSubstr(GetParam().field)));
}

const double kNaN = std::numeric_limits<double>::quiet_NaN();

INSTANTIATE_TEST_SUITE_P(
    Fields, CheckMessageTest,
    ::testing::Values(
        BadOption{"s_min", [](EngineOptions* o) { o->matching.min_similarity = 1.5; }, "s_min",
                  "1.5"},
        BadOption{"s_min_nan", [](EngineOptions* o) { o->matching.min_similarity = kNaN; },
                  "s_min", "nan"},
        BadOption{"ratio", [](EngineOptions* o) { o->matching.max_distance_ratio = 1.7; },
                  "max_distance_ratio", "1.7"},
        BadOption{"N", [](EngineOptions* o) { o->ransac.num_iterations = -3; }, "num_iterations",
                  "-3"},
        BadOption{"t_d", [](EngineOptions* o) { o->ransac.inlier_threshold_px = -0.5; }, "t_d",
                  "-0.5"},
        BadOption{"alpha", [](EngineOptions* o) { o->confidence.alpha = 2.5; }, "alpha", "2.5"},
        BadOption{"t_c", [](EngineOptions* o) { o->confidence.t_c = -0.25; }, "t_c", "-0.25"},
        BadOption{"t_c_match", [](EngineOptions* o) { o->reasoning.t_c_match = 1.75; },
                  "t_c_match", "1.75"},
        BadOption{"h_min", [](EngineOptions* o) { o->augmentation.h_min = 0.75; }, "h_min",
                  "0.75"},
        BadOption{"d_min", [](EngineOptions* o) { o->augmentation.d_min_m = -4; }, "d_min", "-4"},
        BadOption{"t_c_augment", [](EngineOptions* o) { o->augmentation.t_c_augment = 3; },
                  "t_c_augment", "3"},
        BadOption{"max_views", [](EngineOptions* o) { o->augmentation.max_views = 0; },
                  "max_views", "0"},
        BadOption{"min_inliers", [](EngineOptions* o) { o->augmentation.min_inliers_for_new_view = 2; },
                  "min_inliers_for_new_view", "2"},
        BadOption{"contrast", [](EngineOptions* o) { o->features.contrast_threshold = -0.04; },
                  "contrast_threshold", "-0.04"},
        BadOption{"max_features", [](EngineOptions* o) { o->features.max_features = -10; },
                  "max_features", "-10"},
        BadOption{"min_model_keypoints", [](EngineOptions* o) { o->min_model_keypoints = 2; },
                  "min_model_keypoints", "2"},
        BadOption{"min_correspondences", [](EngineOptions* o) { o->min_correspondences = 3; },
                  "min_correspondences", "3"},
        BadOption{"min_inliers_negative", [](EngineOptions* o) { o->min_inliers = -1; },
                  "min_inliers", "-1"},
        BadOption{"new_view_static_keyframes_negative",
                  [](EngineOptions* o) { o->augmentation.new_view_static_keyframes = -1; },
                  "new_view_static_keyframes", "-1"},
        BadOption{"new_view_static_spacing_s_zero",
                  [](EngineOptions* o) { o->augmentation.new_view_static_spacing_s = 0.0; },
                  "new_view_static_spacing_s", "0"},
        BadOption{"new_view_static_radius_px_below_a_tenth",
                  [](EngineOptions* o) { o->augmentation.new_view_static_radius_px = 1e-17; },
                  "new_view_static_radius_px", "1e-17"},
        BadOption{"guided_min_frame_gap_negative",
                  [](EngineOptions* o) { o->track.guided_min_frame_gap = -1; },
                  "guided_min_frame_gap", "-1"},
        BadOption{"new_view_static_radius_px_above_8",
                  [](EngineOptions* o) { o->augmentation.new_view_static_radius_px = 9.0; },
                  "new_view_static_radius_px", "9"},
        BadOption{"min_distinct_inliers_negative",
                  [](EngineOptions* o) { o->min_distinct_inliers = -2; }, "min_distinct_inliers",
                  "-2"},
        BadOption{"max_anisotropy", [](EngineOptions* o) { o->reasoning.sanity.max_anisotropy = 0.5; },
                  "max_anisotropy", "0.5"},
        BadOption{"matcher", [](EngineOptions* o) { o->matcher = "brute"; }, "matcher", "brute"},
        BadOption{"min_inside", [](EngineOptions* o) { o->reasoning.sanity.min_inside_fraction = 1.5; },
                  "min_inside_fraction", "1.5"}),
    [](const ::testing::TestParamInfo<BadOption>& param_info) { return std::string(param_info.param.label); });

// ---- SetOption / GetOption by name.

TEST(SetOptionTest, TableTwoNamesAreSettable) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "N", "250"));
  ASSERT_OK(SetOption(&o, "s_min", "0.8"));
  ASSERT_OK(SetOption(&o, "t_d", "6.5"));
  ASSERT_OK(SetOption(&o, "t_c", "0.2"));
  ASSERT_OK(SetOption(&o, "t_c_match", "0.3"));
  ASSERT_OK(SetOption(&o, "h_min", "1.5"));
  ASSERT_OK(SetOption(&o, "d_min", "1.25"));
  ASSERT_OK(SetOption(&o, "alpha", "0.05"));
  ASSERT_OK(SetOption(&o, "seed", "77"));
  EXPECT_EQ(o.ransac.num_iterations, 250);
  EXPECT_DOUBLE_EQ(o.matching.min_similarity, 0.8);
  EXPECT_DOUBLE_EQ(o.ransac.inlier_threshold_px, 6.5);
  EXPECT_DOUBLE_EQ(o.confidence.t_c, 0.2);
  EXPECT_DOUBLE_EQ(o.reasoning.t_c_match, 0.3);
  EXPECT_DOUBLE_EQ(o.augmentation.h_min, 1.5);
  EXPECT_DOUBLE_EQ(o.augmentation.d_min_m, 1.25);
  EXPECT_DOUBLE_EQ(o.confidence.alpha, 0.05);
  EXPECT_EQ(o.ransac.seed, 77u);
  EXPECT_OK(o.Check());
}

TEST(SetOptionTest, DashesAndUnderscoresAreTheSame) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "t-c-match", "0.33"));
  EXPECT_DOUBLE_EQ(o.reasoning.t_c_match, 0.33);
  ASSERT_OK(SetOption(&o, "min-model-keypoints", "20"));
  EXPECT_EQ(o.min_model_keypoints, 20);
  EXPECT_EQ(*GetOption(o, "min-model-keypoints"), "20");
}

TEST(SetOptionTest, AugmentationSwitch) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "augmentation", "false"));
  EXPECT_FALSE(o.augmentation.enabled);
  ASSERT_OK(SetOption(&o, "augmentation", "true"));
  EXPECT_TRUE(o.augmentation.enabled);
  EXPECT_THAT(SetOption(&o, "augmentation", "perhaps"),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("augmentation"), HasSubstr("perhaps"))));
}

TEST(SetOptionTest, UnknownNameIsInvalidArgumentNamingIt) {
  EngineOptions o = EngineOptions::Defaults();
  EXPECT_THAT(SetOption(&o, "s_max", "0.5"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("s_max")));
  EXPECT_THAT(GetOption(o, "no_such_option"),
              StatusIs(StatusCode::kInvalidArgument, HasSubstr("no_such_option")));
}

TEST(SetOptionTest, UnparsableValueNamesTheOptionAndTheValue) {
  EngineOptions o = EngineOptions::Defaults();
  const EngineOptions before = o;
  EXPECT_THAT(SetOption(&o, "s_min", "zero point nine"),
              StatusIs(StatusCode::kInvalidArgument,
                       AllOf(HasSubstr("s_min"), HasSubstr("zero point nine"))));
  EXPECT_THAT(SetOption(&o, "N", "600.5"),
              StatusIs(StatusCode::kInvalidArgument, AllOf(HasSubstr("N"), HasSubstr("600.5"))));
  EXPECT_THAT(SetOption(&o, "t_d", ""), StatusIs(StatusCode::kInvalidArgument, HasSubstr("t_d")));
  EXPECT_THAT(SetOption(&o, "seed", "-1"), StatusIs(StatusCode::kInvalidArgument, HasSubstr("seed")));
  // A failed set leaves the options unchanged.
  EXPECT_EQ(o.matching.min_similarity, before.matching.min_similarity);
  EXPECT_EQ(o.ransac.num_iterations, before.ransac.num_iterations);
}

TEST(SetOptionTest, RangeChecksAreLeftToCheck) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "s_min", "1.5"));
  EXPECT_THAT(o.Check(), StatusIs(StatusCode::kInvalidArgument,
                                  AllOf(HasSubstr("s_min"), HasSubstr("1.5"))));
}

TEST(SetOptionTest, AlphaAcceptsAFraction) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "alpha", "1/20"));
  EXPECT_DOUBLE_EQ(o.confidence.alpha, 0.05);
}

TEST(DescribeOptionsTest, ListsEveryParameterOfTableTwoWithItsDefault) {
  const std::vector<OptionInfo> all = DescribeOptions();
  std::set<std::string> names;
  const EngineOptions defaults = EngineOptions::Defaults();
  for (const OptionInfo& info : all) {
    EXPECT_TRUE(names.insert(info.name).second) << "duplicate " << info.name;
    EXPECT_FALSE(info.description.empty()) << info.name;
    ASSERT_OK(GetOption(defaults, info.name)) << info.name;
    // Every described option can be set to its own default.
    EngineOptions o = defaults;
    EXPECT_OK(SetOption(&o, info.name, info.default_value)) << info.name;
  }
  // Each described default round-trips: set by name on the paper's preset, it reads back as
  // Defaults() reads (a default printed with too few digits, or parsed into another field, fails).
  const EngineOptions paper = EngineOptions::Paper();
  for (const OptionInfo& info : all) {
    EngineOptions o = paper;
    ASSERT_OK(SetOption(&o, info.name, info.default_value)) << info.name;
    EXPECT_EQ(*GetOption(o, info.name), *GetOption(defaults, info.name)) << info.name;
  }
  for (const char* required : {"N", "s_min", "t_d", "t_c", "t_c_match", "h_min", "d_min", "alpha",
                               "seed", "augmentation", "min_model_keypoints"}) {
    EXPECT_EQ(names.count(required), 1u) << required;
  }
}

TEST(SetOptionTest, ARemovedOptionIsRefusedSayingSo) {
  EngineOptions o = EngineOptions::Defaults();
  for (const char* name : {"upsample_below_px", "track-min-guided-support", "simpler_model"}) {
    EXPECT_TRUE(IsRemovedOption(name)) << name;
    EXPECT_THAT(SetOption(&o, name, "1"),
                StatusIs(StatusCode::kInvalidArgument, HasSubstr("was removed")));
  }
  EXPECT_FALSE(IsRemovedOption("guided_simpler_model"));
  EXPECT_FALSE(IsRemovedOption("s_min"));
}

TEST(DescribeOptionsTest, GetAfterSetRoundTrips) {
  EngineOptions o = EngineOptions::Defaults();
  ASSERT_OK(SetOption(&o, "t_d", "7.25"));
  EXPECT_EQ(*GetOption(o, "t_d"), "7.25");
  ASSERT_OK(SetOption(&o, "N", "123"));
  EXPECT_EQ(*GetOption(o, "N"), "123");
  ASSERT_OK(SetOption(&o, "alpha", "1/20"));
  EXPECT_EQ(*GetOption(o, "alpha"), "0.05");
}

// Each option's setter and getter reach its own field and no other: set to a value other than its
// default, it reads back changed while every other option reads as before.
TEST(DescribeOptionsTest, EachOptionSetsItsOwnFieldOnly) {
  const std::vector<OptionInfo> all = DescribeOptions();
  const EngineOptions defaults = EngineOptions::Defaults();
  int checked = 0;
  for (const OptionInfo& info : all) {
    const std::string& d = info.default_value;
    std::string other;
    int64_t i = 0;
    double x = 0;
    if (d == "true" || d == "false") {
      other = d == "true" ? "false" : "true";
    } else if (ParseInt64(d, &i)) {
      other = std::to_string(i + 1);
    } else if (ParseDouble(d, &x)) {
      other = std::to_string(x + 0.5);
    } else {
      continue;  // the string options (matcher, track_method, ...)
    }
    EngineOptions o = defaults;
    ASSERT_OK(SetOption(&o, info.name, other)) << info.name << " = " << other;
    EXPECT_NE(*GetOption(o, info.name), d) << info.name;
    for (const OptionInfo& rest : all) {
      if (rest.name == info.name) continue;
      EXPECT_EQ(*GetOption(o, rest.name), rest.default_value)
          << "setting " << info.name << " changed " << rest.name;
    }
    ++checked;
  }
  EXPECT_GT(checked, 90);
}

// deploy/reacq-server.conf lists engine options commented out "with its value in the default
// preset": each such line must name a known option and show its default (an example value shown
// there was once taken for the default).
TEST(DeployConfigTest, CommentedEngineOptionsShowTheirDefaults) {
  std::ifstream in(std::string(REACQ_SOURCE_DIR) + "/deploy/reacq-server.conf");
  ASSERT_TRUE(in.good());
  const EngineOptions defaults = EngineOptions::Defaults();
  const std::regex line_re(R"(^# ([A-Za-z_][A-Za-z0-9_]*) = (\S+)(\s.*)?$)");
  bool in_engine = false;
  int checked = 0;
  std::set<std::string> shown_names;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '[') in_engine = line == "[engine]";
    std::smatch m;
    if (!in_engine || !std::regex_match(line, m, line_re)) continue;
    const std::string name = m[1], value = m[2];
    SCOPED_TRACE(line);
    StatusOr<std::string> want = GetOption(defaults, name);
    ASSERT_OK(want);
    EngineOptions shown = defaults;
    ASSERT_OK(SetOption(&shown, name, value));
    StatusOr<std::string> got = GetOption(shown, name);
    ASSERT_OK(got);
    EXPECT_EQ(*got, *want) << name << " is shown as " << value;
    ++checked;
    shown_names.insert(name);
  }
  // The file documents the deployer's settings, all of them and nothing else.
  std::set<std::string> settings;
  for (const OptionInfo& info : DescribeOptions()) {
    if (info.tier == OptionTier::kSetting) settings.insert(info.name);
  }
  EXPECT_EQ(shown_names, settings);
  EXPECT_EQ(checked, static_cast<int>(settings.size()));
}

// Three tiers: at most 20 settings, a few experiments, the rest tuning parameters; every name the
// tier lists hold is an option (a renamed option would silently become a tuning parameter).
TEST(OptionTiersTest, AtMostTwentySettingsAndEveryTieredNameExists) {
  int settings = 0, experiments = 0, tuning = 0;
  for (const OptionInfo& info : DescribeOptions()) {
    switch (info.tier) {
      case OptionTier::kSetting: ++settings; break;
      case OptionTier::kExperiment: ++experiments; break;
      case OptionTier::kTuning: ++tuning; break;
    }
  }
  EXPECT_GT(settings, 0);
  EXPECT_LE(settings, 20);
  EXPECT_GT(experiments, 0);
  EXPECT_GT(tuning, settings);
  const std::vector<std::string> tiered = TieredOptionNames();
  EXPECT_EQ(static_cast<int>(tiered.size()), settings + experiments);  // no name listed twice
  for (const std::string& name : tiered) {
    EXPECT_OK(GetOption(EngineOptions::Defaults(), name)) << name;
  }
  EXPECT_STREQ(TierName(OptionTier::kSetting), "setting");
  EXPECT_STREQ(TierName(OptionTier::kTuning), "tuning");
  EXPECT_STREQ(TierName(OptionTier::kExperiment), "experiment");
}

}  // namespace
}  // namespace reacq
