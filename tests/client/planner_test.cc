// Unit tests of the planner's language library: parsing, normalisation, scoring, grounding.
#include <gtest/gtest.h>

#include "client/planner/grounding.h"
#include "client/planner/language.h"

namespace reacq::planner {
namespace {

TEST(EditDistance, CountsInsertionsDeletionsSubstitutionsAndTranspositions) {
  EXPECT_EQ(EditDistance("pallet", "pallet"), 0);
  EXPECT_EQ(EditDistance("pallet", "palet"), 1);
  EXPECT_EQ(EditDistance("forklift", "forklfit"), 1);  // transposition
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(EditDistance("", "abc"), 3);
}

TEST(NormalizeWords, LowercasesSingularisesDropsFillerAndAppliesSynonyms) {
  EXPECT_EQ(NormalizeWords("The Pallet of TIRES!"), (std::vector<std::string>{"pallet", "tire"}));
  EXPECT_EQ(NormalizeWords("boxes of batteries"), (std::vector<std::string>{"box", "battery"}));
  EXPECT_EQ(NormalizeWords("the washer"), (std::vector<std::string>{"washing", "machine"}));
  EXPECT_EQ(NormalizeWords("a glass"), (std::vector<std::string>{"glass"}));
  EXPECT_EQ(NormalizeWords("box 2"), (std::vector<std::string>{"box", "2"}));
}

TEST(GroundingScore, IsOneForTheSameWordsInAnyOrder) {
  EXPECT_DOUBLE_EQ(GroundingScore("the pallet of tires", "tire pallet"), 1.0);
  EXPECT_DOUBLE_EQ(GroundingScore("fork lift", "forklift"), 1.0);
  EXPECT_GT(GroundingScore("tire palet", "tire pallet"), 0.85);
  EXPECT_LT(GroundingScore("blue truck", "red truck"), 0.5);  // contradicting colour
  EXPECT_LT(GroundingScore("box 1", "box 2"), 0.6);           // numbers must match exactly
  EXPECT_EQ(GroundingScore("ladder", "generator"), 0.0);
}

TEST(Ground, ExactUniqueMatchWinsOverNearMatches) {
  const std::vector<NamedObject> objects = {{1, "box"}, {2, "blue box"}};
  const GroundingResult r = Ground("the box", objects);
  ASSERT_EQ(r.status, GroundingStatus::kOk);
  EXPECT_EQ(r.object.id, 1);
}

TEST(Ground, UnknownNamesTheClosestButReturnsNoObject) {
  const std::vector<NamedObject> objects = {{1, "washing machine"}, {2, "generator"}};
  const GroundingResult r = Ground("coffee machine", objects);
  ASSERT_EQ(r.status, GroundingStatus::kUnknown);
  EXPECT_EQ(r.object.id, 0);
  ASSERT_EQ(r.candidates.size(), 1u);
  EXPECT_EQ(r.candidates[0].name, "washing machine");
}

TEST(Ground, AWordOfTheNameGroundsButATypoOfOneDoesNot) {
  const std::vector<NamedObject> objects = {{1, "yellow gas cylinder"}, {2, "tire pallet"}};
  GroundingResult r = Ground("the cylinder", objects);
  ASSERT_EQ(r.status, GroundingStatus::kOk);
  EXPECT_EQ(r.object.id, 1);
  r = Ground("fire", objects);  // one edit from "tire": not enough on its own
  EXPECT_EQ(r.status, GroundingStatus::kUnknown);
  EXPECT_EQ(r.object.id, 0);
}

TEST(Ground, NamesHoldingEveryWordAreAmbiguousWhateverTheirLength) {
  const std::vector<NamedObject> objects = {{1, "old man graffiti"}, {2, "chicken graffiti"}};
  const GroundingResult r = Ground("the graffiti", objects);
  ASSERT_EQ(r.status, GroundingStatus::kAmbiguous);
  EXPECT_EQ(r.candidates.size(), 2u);
  EXPECT_EQ(Ground("the old man", objects).object.id, 1);
  EXPECT_EQ(Ground("chicken grafitti", objects).object.id, 2);
}

TEST(Ground, NothingToGroundAgainstIsUnknown) {
  EXPECT_EQ(Ground("tire pallet", {}).status, GroundingStatus::kUnknown);
  EXPECT_EQ(Ground("the", {{1, "tire pallet"}}).status, GroundingStatus::kUnknown);
}

TEST(Ground, AmbiguousListsOnlyTheConfusableCandidates) {
  const std::vector<NamedObject> objects = {{1, "tire pallet"}, {2, "wood pallet"}, {3, "truck"}};
  const GroundingResult r = Ground("pallet", objects);
  ASSERT_EQ(r.status, GroundingStatus::kAmbiguous);
  ASSERT_EQ(r.candidates.size(), 2u);
  EXPECT_EQ(r.object.id, 0);
}

TEST(GroundingOptions, CheckNamesTheBadField) {
  GroundingOptions options;
  EXPECT_EQ(options.Check(), "");
  options.min_score = 0.0;
  EXPECT_NE(options.Check().find("min_score"), std::string::npos);
  options = {};
  options.ambiguity_margin = -1;
  EXPECT_NE(options.Check().find("ambiguity_margin"), std::string::npos);
}

TEST(ParseCommand, SplitsPutIntoObjectAndDestination) {
  const auto cmd = ParseCommand("Please put the spare tire on top of the red truck.");
  ASSERT_TRUE(cmd.ok()) << cmd.status().ToString();
  EXPECT_EQ(cmd->action, Action::kPut);
  EXPECT_EQ(cmd->object, "the spare tire");
  EXPECT_EQ(cmd->destination, "the red truck");
  EXPECT_EQ(cmd->target(), "the red truck");
  EXPECT_FALSE(cmd->object_is_pronoun);
}

TEST(ParseCommand, RecognisesPronounsAndContractions) {
  auto cmd = ParseCommand("put it on the truck");
  ASSERT_TRUE(cmd.ok());
  EXPECT_TRUE(cmd->object_is_pronoun);
  cmd = ParseCommand("where's the generator?");
  ASSERT_TRUE(cmd.ok());
  EXPECT_EQ(cmd->action, Action::kWhereIs);
  EXPECT_EQ(cmd->object, "the generator");
  cmd = ParseCommand("pick that up");
  ASSERT_TRUE(cmd.ok());
  EXPECT_EQ(cmd->action, Action::kPickUp);
  EXPECT_TRUE(cmd->object_is_pronoun);
}

TEST(ParseCommand, RejectsCommandsWithoutActionOrObject) {
  auto cmd = ParseCommand("sing a song");
  ASSERT_FALSE(cmd.ok());
  EXPECT_EQ(cmd.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(cmd.status().message().find("no action recognised"), std::string::npos);
  cmd = ParseCommand("go to the");
  ASSERT_FALSE(cmd.ok());
  EXPECT_NE(cmd.status().message().find("names no object"), std::string::npos);
  EXPECT_FALSE(ParseCommand("   ").ok());
}

}  // namespace
}  // namespace reacq::planner
