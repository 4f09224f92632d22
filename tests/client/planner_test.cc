// Unit tests of the planner's language library: parsing, normalisation, scoring, grounding,
// relations and plans; the issue-15 table as explicit tests.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>

#include "client/planner/grounding.h"
#include "client/planner/language.h"
#include "client/planner/plan.h"
#include "core/common/text.h"

namespace reacq::planner {
namespace {

// The planner's word similarity counts a transposition as one edit (core/common/text.h).
TEST(EditDistance, CountsInsertionsDeletionsSubstitutionsAndTranspositions) {
  EXPECT_EQ(EditDistance("pallet", "pallet", true), 0);
  EXPECT_EQ(EditDistance("pallet", "palet", true), 1);
  EXPECT_EQ(EditDistance("forklift", "forklfit", true), 1);  // transposition
  EXPECT_EQ(EditDistance("forklift", "forklfit"), 2);        // without: two substitutions
  EXPECT_EQ(EditDistance("kitten", "sitting", true), 3);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(EditDistance("", "abc", true), 3);
  EXPECT_EQ(EditDistance("abc", ""), 3);
  EXPECT_EQ(EditDistance("ca", "abc", true), 3);  // OSA, not unrestricted Damerau (2)
}

TEST(NormalizeWords, LowercasesSingularisesDropsFillerAndAppliesSynonyms) {
  EXPECT_EQ(NormalizeWords("The Pallet of TIRES!"), (std::vector<std::string>{"pallet", "tire"}));
  EXPECT_EQ(NormalizeWords("boxes of batteries"), (std::vector<std::string>{"box", "battery"}));
  EXPECT_EQ(NormalizeWords("the washer"), (std::vector<std::string>{"washing", "machine"}));
  EXPECT_EQ(NormalizeWords("a glass"), (std::vector<std::string>{"glass"}));
  EXPECT_EQ(NormalizeWords("box 2"), (std::vector<std::string>{"box", "2"}));
  // Plurals the suffix rules do not know, from WordNet's morphology.
  EXPECT_EQ(NormalizeWords("the geese"), (std::vector<std::string>{"goose"}));
  EXPECT_EQ(NormalizeWords("two cacti"), (std::vector<std::string>{"2", "cactus"}));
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

// Issue 34: WordNet is evidence with a score, never an authority over a taught name.
TEST(Ground, TheLexiconIsEvidenceBelowATaughtName) {
  // A synonym grounds when nothing else matches, with a score below an exact match.
  const GroundingResult cask = Ground("the cask", {{1, "oil drum"}, {2, "kettle"}});
  ASSERT_EQ(cask.status, GroundingStatus::kOk);  // cask -> barrel; drum -> barrel (table)
  EXPECT_EQ(cask.object.id, 1);
  EXPECT_LT(cask.object.score, 1.0);
  EXPECT_EQ(Ground("the wastebin", {{1, "trash can"}, {2, "sofa"}}).object.id, 1);
  // A hypernym grounds only at min_score on its own: "computer" is 4 levels above "laptop".
  const GroundingResult computer = Ground("the computer", {{1, "laptop"}, {2, "sofa"}});
  ASSERT_EQ(computer.status, GroundingStatus::kOk);
  EXPECT_LT(computer.object.score, 0.7);
  // ... but not "box" for "engine crate": a crate is a box, the name says more.
  EXPECT_EQ(Ground("the box", {{1, "engine crate"}, {2, "sofa"}}).status,
            GroundingStatus::kUnknown);
  // An exact word of a taught name wins outright: WordNet calls a generator a machine.
  const GroundingResult machine = Ground("the machine", {{1, "washing machine"}, {2, "generator"}});
  ASSERT_EQ(machine.status, GroundingStatus::kOk);
  EXPECT_EQ(machine.object.id, 1);
  // A rare sense is no synonym: "car" is "machine" only in machine's 4th sense.
  EXPECT_EQ(Ground("the car", {{1, "coffee machine"}}).status, GroundingStatus::kUnknown);
  // Every word must be accounted for: a drill is a tool, "the tool box" is not the drill.
  EXPECT_EQ(Ground("the tool box", {{1, "drill"}}).status, GroundingStatus::kUnknown);
  // Numbers and attributes are never replaced: "3" is not "three" nor a "trio".
  EXPECT_EQ(Ground("box 3", {{1, "box"}}).status, GroundingStatus::kUnknown);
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

// ---------------------------------------------------------------------------------------------
// Parsing.

std::string Describe(std::string_view command) {
  const auto parsed = ParseCommand(command);
  if (!parsed.ok()) return "error: " + parsed.status().message();
  std::string out;
  for (const ParsedClause& c : parsed->clauses) {
    out += (out.empty() ? "" : "; ") + c.readings.front().Describe();
  }
  return out;
}

TEST(ParseCommand, SplitsSequencesIntoClauses) {
  EXPECT_EQ(Describe("go to the generator and then pick up the tire pallet"),
            "go_to [the generator]; pick_up [the tire pallet]");
  EXPECT_EQ(Describe("go to the forklift, then pick up the spare tire"),
            "go_to [the forklift]; pick_up [the spare tire]");
  EXPECT_EQ(Describe("go to the generator and pick it up"),
            "go_to [the generator]; pick_up [PRONOUN it]");
  // "and" before a noun phrase is a list of objects, not a new clause.
  EXPECT_EQ(Describe("pick up the tire pallet and the spare tire"),
            "pick_up [the tire pallet] [the spare tire]");
}

TEST(ParseCommand, VocativesAndPolitenessAreNotVerbs) {
  EXPECT_EQ(Describe("bot, grab the pallet of tires"), "pick_up [the pallet of tires]");
  EXPECT_EQ(Describe("Hey robot! Could you please fetch me the spare tire, thanks"),
            "bring [the spare tire]");
  EXPECT_EQ(Describe("would you mind picking up the red crate?"), "pick_up [the red crate]");
}

TEST(ParseCommand, RelationsCarryTheirOwnLandmark) {
  EXPECT_EQ(Describe("pick up the crate next to the generator"),
            "pick_up [the crate | near: [the generator]]");
  EXPECT_EQ(Describe("pick up the pallet that is next to the washing machine"),
            "pick_up [the pallet | near: [the washing machine]]");
  EXPECT_EQ(Describe("grab the cylinder to the left of the washing machine"),
            "pick_up [the cylinder | left_of: [the washing machine]]");
  EXPECT_EQ(Describe("go to the crate next to the pallet near the generator"),
            "go_to [the crate | near: [the pallet | near: [the generator]]]");
  EXPECT_EQ(Describe("grab the barrel on the left"), "pick_up [the barrel | leftmost]");
  EXPECT_EQ(Describe("pick up the crate that is not next to the generator"),
            "pick_up [the crate | not near: [the generator]]");
}

TEST(ParseCommand, NegationAndExclusions) {
  EXPECT_EQ(Describe("don't pick up the generator"), "NOT pick_up [the generator]");
  EXPECT_EQ(Describe("pick up the crate, not the engine crate"),
            "pick_up [the crate | except: [the engine crate]]");
  // The elided head of "the red one" is the crate.
  EXPECT_EQ(Describe("pick up the crate but not the red one"),
            "pick_up [the crate | except: [the red crate]]");
}

TEST(ParseCommand, PutHasADestinationAndMayHaveSeveralReadings) {
  auto parsed = ParseCommand("Please put the spare tire on top of the red truck.");
  ASSERT_TRUE(parsed.ok()) << parsed.status().ToString();
  ASSERT_EQ(parsed->clauses.size(), 1u);
  const Clause& c = parsed->clauses[0].readings.front();
  EXPECT_EQ(c.action, Action::kPut);
  ASSERT_EQ(c.objects.size(), 1u);
  EXPECT_EQ(c.objects[0].text, "the spare tire");
  ASSERT_EQ(c.destination.size(), 1u);
  EXPECT_EQ(c.destination[0].text, "the red truck");
  parsed = ParseCommand("put the crate next to the generator on the truck");
  ASSERT_TRUE(parsed.ok());
  EXPECT_GE(parsed->clauses[0].readings.size(), 2u);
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
  EXPECT_FALSE(ParseCommand("go to the generator and then dance").ok());
}

// ---------------------------------------------------------------------------------------------
// Relations and plans.

WorldObject At(int64_t id, const std::string& name, double x, double y) {
  WorldObject o;
  o.id = id;
  o.name = name;
  // The robot stood view_distance_m before the object, looking along +x.
  o.world = WorldPosition{x - PlanOptions().view_distance_m, y, 0, 0};
  return o;
}

WorldObject InImage(int64_t id, const std::string& name, const std::string& camera, double cx) {
  WorldObject o;
  o.id = id;
  o.name = name;
  o.image = ImagePosition{camera, cx, 300, 80, 120};
  return o;
}

TEST(RelationScore, FromWorldEstimatesThenImagePositionsElseUnknown) {
  const WorldObject landmark = At(1, "generator", 0, 0);
  EXPECT_GT(RelationScore(Relation::kNear, At(2, "a", 1, 0), landmark), 0.9);
  EXPECT_LT(RelationScore(Relation::kNear, At(2, "a", 15, 0), landmark), 0.01);
  EXPECT_GT(RelationScore(Relation::kLeftOf, At(2, "a", 0, 2), landmark), 0.9);  // +y is left
  EXPECT_LT(RelationScore(Relation::kLeftOf, At(2, "a", 0, -2), landmark), 0.1);
  EXPECT_GT(RelationScore(Relation::kInFrontOf, At(2, "a", -2, 0), landmark), 0.9);
  EXPECT_GT(RelationScore(Relation::kBehind, At(2, "a", 2, 0), landmark), 0.9);
  const WorldObject a = InImage(3, "a", "shelf", 100), b = InImage(4, "b", "shelf", 400);
  EXPECT_GT(RelationScore(Relation::kLeftOf, a, b), 0.5);
  EXPECT_LT(RelationScore(Relation::kRightOf, a, b), 0.1);
  EXPECT_TRUE(std::isnan(RelationScore(Relation::kInFrontOf, a, b)));  // an image cannot tell
  EXPECT_TRUE(std::isnan(RelationScore(Relation::kNear, a, InImage(5, "c", "hall", 100))));
  EXPECT_TRUE(std::isnan(RelationScore(Relation::kNear, a, landmark)));
}

// The five objects of the issue, with world estimates: the engine crate by the generator, the
// tire pallet by the washing machine, the red crate away from both.
std::vector<WorldObject> IssueWorld(bool with_positions) {
  std::vector<WorldObject> objects = {At(1, "tire pallet", 11, 2), At(2, "generator", 0, 0),
                                      At(3, "washing machine", 10, 0),
                                      At(4, "engine crate", 1.5, 0.5), At(5, "red crate", 20, 5)};
  if (!with_positions) {
    for (WorldObject& o : objects) o.world.reset();
  }
  return objects;
}

std::string Steps(const Plan& plan) {
  std::string out;
  for (const PlanStep& s : plan.steps) {
    out += (out.empty() ? "" : "; ") + std::string(ActionName(s.action));
    if (s.object.id != 0) out += " " + s.object.name;
    if (s.has_destination && s.destination.id != 0) out += " -> " + s.destination.name;
  }
  return out;
}

TEST(IssueTable, SequenceIsTwoSteps) {
  const Plan plan =
      MakePlan("go to the generator and then pick up the tire pallet", IssueWorld(true));
  EXPECT_EQ(plan.status, "ok");
  EXPECT_EQ(Steps(plan), "go_to generator; pick_up tire pallet");
}

TEST(IssueTable, TheCrateNextToTheGeneratorIsTheNearestCrateNeverTheGenerator) {
  Plan plan = MakePlan("pick up the crate next to the generator", IssueWorld(true));
  EXPECT_EQ(plan.status, "ok") << plan.message;
  ASSERT_EQ(plan.steps.size(), 1u);
  EXPECT_EQ(plan.steps[0].object.name, "engine crate");
  EXPECT_EQ(plan.steps[0].landmark.name, "generator");
  EXPECT_EQ(plan.steps[0].relation, Relation::kNear);
  EXPECT_GT(plan.steps[0].score, 0.5);
  // Without world estimates: ambiguous, both crates listed, a question to ask.
  plan = MakePlan("pick up the crate next to the generator", IssueWorld(false));
  EXPECT_EQ(plan.status, "ambiguous");
  ASSERT_EQ(plan.steps.size(), 1u);
  EXPECT_EQ(plan.steps[0].object.id, 0);
  ASSERT_EQ(plan.steps[0].candidates.size(), 2u);
  EXPECT_EQ(plan.question, "which crate: the engine crate or the red crate?");
}

TEST(IssueTable, ThePalletNextToTheWashingMachineIsTheTirePallet) {
  for (bool positions : {true, false}) {
    const Plan plan =
        MakePlan("pick up the pallet that is next to the washing machine", IssueWorld(positions));
    EXPECT_EQ(plan.status, "ok") << plan.message;
    ASSERT_EQ(plan.steps.size(), 1u);
    EXPECT_EQ(plan.steps[0].object.name, "tire pallet");
    EXPECT_EQ(plan.steps[0].landmark.name, "washing machine");
  }
  // The only pallet, but far from the generator: not what was described.
  const Plan far = MakePlan("pick up the pallet next to the generator", IssueWorld(true));
  EXPECT_EQ(far.status, "unknown");
  EXPECT_EQ(far.steps.at(0).object.id, 0);
}

TEST(IssueTable, AVocativeIsNotAVerb) {
  const Plan plan = MakePlan("bot, grab the pallet of tires", IssueWorld(true));
  EXPECT_EQ(plan.status, "ok");
  EXPECT_EQ(Steps(plan), "pick_up tire pallet");
}

TEST(IssueTable, BringMoveStop) {
  EXPECT_EQ(Steps(MakePlan("I need the tire pallet", IssueWorld(true))), "bring tire pallet");
  EXPECT_EQ(Steps(MakePlan("move the engine crate", IssueWorld(true))), "move engine crate");
  const Plan stop = MakePlan("stop", IssueWorld(true));
  EXPECT_EQ(stop.status, "ok");
  EXPECT_EQ(Steps(stop), "stop");
}

// Issue 34: phrasings the templates do not hold, read from the Link Grammar parse.
TEST(MakePlan, SerialVerbsPolitePreamblesAndVerblessCommands) {
  const auto world = IssueWorld(true);
  EXPECT_EQ(Steps(MakePlan("go pick up the red crate", world)), "pick_up red crate");
  EXPECT_EQ(Steps(MakePlan("may I ask you to go to the generator", world)), "go_to generator");
  EXPECT_EQ(Steps(MakePlan("hurry and fetch the tire pallet", world)), "bring tire pallet");
  EXPECT_EQ(Steps(MakePlan("first the generator, then the washing machine", world)),
            "go_to generator; go_to washing machine");
  EXPECT_EQ(Steps(MakePlan("back to the generator", world)), "go_to generator");
  EXPECT_EQ(Steps(MakePlan("get the crate with the engine in it", world)), "pick_up engine crate");
  EXPECT_EQ(Steps(MakePlan("red crate, pick up", world)), "pick_up red crate");
  // Not commands to act on: a subject, a condition, a report.
  EXPECT_EQ(MakePlan("the red crate has to go to the generator", world).status, "not_understood");
  EXPECT_EQ(MakePlan("only pick up the red crate if it is next to the generator", world).status,
            "not_understood");
  EXPECT_EQ(MakePlan("roger, picking up the red crate", world).status, "not_understood");
  // Questions and statements are not commands, however the parser reads their verbs.
  for (const char* said :
       {"why did you pick up the red crate", "did you go to the generator",
        "I picked up the red crate", "he will go to the generator",
        "do you want to pick up the red crate", "unless I say so, go to the generator",
        "if the red crate is free, go to the generator"}) {
    EXPECT_EQ(MakePlan(said, world).status, "not_understood") << said;
  }
  // A tour needs a word that says "in order", and takes no negation and no sentence.
  for (const char* said : {"no red crate, then the generator", "the red crate? the generator?",
                           "the generator is broken, then the washing machine"}) {
    EXPECT_EQ(MakePlan(said, world).status, "not_understood") << said;
  }
  // A negation or a correction with nothing after it takes back what came before.
  for (const char* said :
       {"go to the generator, don't", "go to the generator. no.", "pick up the red crate, never"}) {
    EXPECT_EQ(MakePlan(said, world).status, "refused") << said;
  }
  // A polite condition is only tone; "bring" is no gerund.
  EXPECT_EQ(Steps(MakePlan("if it's not too much trouble, bring me the red crate", world)),
            "bring red crate");
  EXPECT_EQ(Steps(MakePlan("when you are ready, go to the generator", world)), "go_to generator");
  // A negation in the preamble refuses.
  EXPECT_EQ(MakePlan("please do not pick up the red crate", world).status, "refused");
  EXPECT_EQ(Steps(MakePlan("please don't forget to pick up the red crate", world)),
            "pick_up red crate");
}

TEST(MakePlan, AnUnknownDestinationIsAQuestionAboutItAlone) {
  const Plan plan = MakePlan("take the engine crate to the truck", IssueWorld(true));
  EXPECT_EQ(plan.status, "unknown");
  ASSERT_EQ(plan.steps.size(), 1u);
  EXPECT_EQ(plan.steps[0].object.name, "engine crate");  // the object stays grounded
  EXPECT_EQ(plan.steps[0].unresolved, "destination");
  EXPECT_EQ(plan.steps[0].destination.id, 0);
  EXPECT_NE(plan.question.find("where should the engine crate go"), std::string::npos)
      << plan.question;
  EXPECT_NE(plan.question.find("the truck"), std::string::npos) << plan.question;
  // A later step that names nothing known: the rest stays grounded, the plan asks.
  const Plan two = MakePlan("go to the generator and then to the truck", IssueWorld(true));
  EXPECT_EQ(two.status, "unknown");
  ASSERT_EQ(two.steps.size(), 2u);
  EXPECT_EQ(two.steps[0].object.name, "generator");
  EXPECT_FALSE(two.question.empty());
  // One unknown object alone: no question (nothing grounded to ask around), as before.
  EXPECT_TRUE(MakePlan("go to the truck", IssueWorld(true)).question.empty());
}

TEST(MakePlan, TheLandmarkIsNeverTheTarget) {
  // The only other crate is the answer, whatever the distances.
  const Plan plan = MakePlan("pick up the crate next to the red crate", IssueWorld(true));
  ASSERT_EQ(plan.steps.size(), 1u);
  EXPECT_NE(plan.steps[0].object.name, "red crate");
}

TEST(MakePlan, ItIsThePreviousClausesObjectOrTheContext) {
  const auto world = IssueWorld(true);
  Plan plan = MakePlan("pick up the engine crate and put it next to the washing machine", world);
  EXPECT_EQ(plan.status, "ok");
  EXPECT_EQ(Steps(plan), "pick_up engine crate; put engine crate -> washing machine");
  EXPECT_EQ(plan.last_object_id, 4);
  plan = MakePlan("pick it up", world, /*context_object_id=*/2);
  EXPECT_EQ(Steps(plan), "pick_up generator");
  plan = MakePlan("pick it up", world, 0);
  EXPECT_EQ(plan.status, "unknown");
  EXPECT_EQ(plan.last_object_id, 0);
}

TEST(MakePlan, NegationRefusesOrExcludesButNeverActs) {
  const auto world = IssueWorld(true);
  Plan plan = MakePlan("don't pick up the generator", world);
  EXPECT_EQ(plan.status, "refused");
  EXPECT_TRUE(plan.steps.empty());
  plan = MakePlan("pick up the crate, not the engine crate", world);
  EXPECT_EQ(Steps(plan), "pick_up red crate");
  plan = MakePlan("don't pick up the engine crate, pick up the crate", world);
  EXPECT_EQ(plan.status, "ok");
  EXPECT_EQ(Steps(plan), "pick_up red crate");
  ASSERT_EQ(plan.excluded.size(), 1u);
  EXPECT_EQ(plan.excluded[0].name, "engine crate");
}

TEST(MakePlan, OkOnlyWhenEveryStepIsGrounded) {
  const Plan plan = MakePlan("go to the generator and then pick up the crate", IssueWorld(true));
  EXPECT_EQ(plan.status, "ambiguous");
  ASSERT_EQ(plan.steps.size(), 2u);
  EXPECT_EQ(plan.steps[0].status, GroundingStatus::kOk);
  EXPECT_EQ(plan.steps[1].status, GroundingStatus::kAmbiguous);
  EXPECT_EQ(plan.question, "which crate: the engine crate or the red crate?");
  EXPECT_EQ(MakePlan("go to the ladder and then stop", IssueWorld(true)).status, "unknown");
  EXPECT_EQ(MakePlan("dance", IssueWorld(true)).status, "not_understood");
}

TEST(PlanOptions, CheckNamesTheBadField) {
  PlanOptions options;
  EXPECT_EQ(options.Check(), "");
  options.near_scale_m = 0;
  EXPECT_NE(options.Check().find("near_scale_m"), std::string::npos);
}

TEST(MakePlan, NamesThatSayASideOrANumberWinOverPositions) {
  // Seen looking along +x: +y is to the left, so the door named "right door" is on the left.
  const std::vector<WorldObject> world = {At(1, "left door", 10, 0), At(2, "right door", 10, 5),
                                          At(3, "box", 0, 0), At(4, "box 2", 5, 5)};
  EXPECT_EQ(Steps(MakePlan("go to the left door", world)), "go_to left door");
  EXPECT_EQ(Steps(MakePlan("go to the right door", world)), "go_to right door");
  EXPECT_EQ(MakePlan("go to the door on the left", world).status, "ambiguous");  // they disagree
  EXPECT_EQ(Steps(MakePlan("pick up box two", world)), "pick_up box 2");
  EXPECT_EQ(MakePlan("pick up box 3", world).status, "unknown");
}

TEST(MakePlan, ThemIsEveryObjectItAfterSeveralIsAQuestion) {
  const auto world = IssueWorld(true);
  Plan plan = MakePlan(
      "pick up the red crate and the engine crate and put them next to the generator", world);
  EXPECT_EQ(plan.status, "ok");
  EXPECT_EQ(Steps(plan),
            "pick_up red crate; pick_up engine crate; put red crate -> generator; "
            "put engine crate -> generator");
  plan = MakePlan("pick up the red crate and the engine crate and put it next to the generator",
                  world);
  EXPECT_EQ(plan.status, "ambiguous");
}

TEST(MakePlan, ACorrectionReplacesWhatCameBefore) {
  const auto world = IssueWorld(true);
  EXPECT_EQ(Steps(MakePlan("pick up the red crate, no, the engine crate", world)),
            "pick_up engine crate");
  EXPECT_EQ(Steps(MakePlan("pick up the red crate. No, pick up the engine crate.", world)),
            "pick_up engine crate");
  EXPECT_EQ(Steps(MakePlan("go to the generator before picking up the red crate", world)),
            "go_to generator; pick_up red crate");
  EXPECT_EQ(Steps(MakePlan("pick up the red crate after going to the generator", world)),
            "go_to generator; pick_up red crate");
}

TEST(MakePlan, HostileInputIsBoundedAndNeverInventsObjects) {
  const auto world = IssueWorld(true);
  // Too long: refused at once.
  std::string very_long;
  for (int i = 0; i < 5000; ++i) very_long += "pick up the crate next to ";
  EXPECT_EQ(MakePlan(very_long, world).status, "not_understood");
  // Word salad from the grammar's own words, up to the length limit: any status, but only known
  // objects, the landmark never the target, and bounded time.
  const std::vector<std::string> vocabulary = {
      "pick",    "up",      "the",     "crate", "next",  "to",   "generator", "and",  "then",
      "put",     "it",      "on",      "not",   "don't", "red",  "engine",    "tire", "pallet",
      "washing", "machine", ",",       "or",    "of",    "left", "behind",    "in",   "front",
      "bot",     "please",  "stop",    "move",  "bring", "me",   "that",      "one",  "between",
      "before",  "after",   "closest", "go",    "where", "is",   "have",      "you",  "seen"};
  uint32_t seed = 12345;
  auto next = [&seed] {
    seed = seed * 1664525u + 1013904223u;
    return seed >> 8;
  };
  const auto start = std::chrono::steady_clock::now();
  for (int n = 0; n < 2000; ++n) {
    std::string command;
    const int words = 1 + static_cast<int>(next() % 40);
    for (int w = 0; w < words; ++w) command += vocabulary[next() % vocabulary.size()] + " ";
    const Plan plan = MakePlan(command, world, static_cast<int64_t>(next() % 6));
    for (const PlanStep& s : plan.steps) {
      EXPECT_TRUE(s.object.id >= 0 && s.object.id <= 5) << command;
      if (s.landmark.id != 0) {
        EXPECT_NE(s.landmark.id, s.object.id) << command;
      }
      if (plan.status == "ok" && s.action != Action::kStop) {
        EXPECT_NE(s.object.id, 0) << command;
      }
    }
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(seconds, 20.0) << "2000 random commands took " << seconds << " s";
}

}  // namespace
}  // namespace reacq::planner
