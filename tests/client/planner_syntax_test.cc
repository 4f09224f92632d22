// The planner's two outside sources of knowledge (issue 34): the Link Grammar parse
// (client/planner/syntax.h) and the WordNet lexicon (client/planner/lexicon.h), on Debian's
// dictionaries. Fails, saying so, when a dictionary is not installed: scripts/install-deps.sh
// installs both.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "client/planner/lexicon.h"
#include "client/planner/syntax.h"

namespace reacq::planner {
namespace {

using Words = std::vector<std::string>;

bool HasLink(const Syntax& s, size_t left, size_t right, const std::string& label_prefix) {
  return std::any_of(s.links.begin(), s.links.end(), [&](const SyntaxLink& l) {
    return static_cast<size_t>(l.left) == left && static_cast<size_t>(l.right) == right &&
           l.label.rfind(label_prefix, 0) == 0;
  });
}

TEST(LinkParser, TagsTheVerbsOfASerialVerbCommandAndLinksThem) {
  ASSERT_TRUE(LinkParser::Get().Available()) << "link-grammar-dictionaries-en is not installed";
  const auto s = LinkParser::Get().Parse({"go", "pick", "up", "the", "red", "crate"});
  ASSERT_TRUE(s.has_value());
  ASSERT_EQ(s->words.size(), 6u);
  EXPECT_EQ(s->null_count, 0);
  EXPECT_TRUE(s->IsVerb(0));  // go
  EXPECT_TRUE(s->IsVerb(1));  // pick
  EXPECT_TRUE(s->IsNoun(5));  // crate
  EXPECT_FALSE(s->IsVerb(5));
  EXPECT_TRUE(HasLink(*s, 0, 1, "I"));  // go -I- pick: the verb after the motion
  EXPECT_TRUE(HasLink(*s, 1, 2, "K"));  // pick -K- up: the particle
  EXPECT_TRUE(HasLink(*s, 1, 5, "O"));  // pick -O- crate: the object
}

TEST(LinkParser, PrepositionalPhrasesAndNegation) {
  ASSERT_TRUE(LinkParser::Get().Available());
  const auto with = LinkParser::Get().Parse({"get", "the", "crate", "with", "the", "engine"});
  ASSERT_TRUE(with.has_value());
  EXPECT_TRUE(with->IsNoun(2));
  EXPECT_TRUE(with->IsNoun(5));
  const auto neg = LinkParser::Get().Parse({"do", "not", "go", "near", "the", "water", "tank"});
  ASSERT_TRUE(neg.has_value());
  EXPECT_TRUE(HasLink(*neg, 0, 1, "N"));  // do -N- not
  EXPECT_TRUE(neg->IsVerb(2));
}

TEST(LinkParser, UnknownWordsAreGuessedAndCountAsNouns) {
  ASSERT_TRUE(LinkParser::Get().Available());
  // "forklift" is not in the dictionary: the parser guesses its part of speech.
  const auto s = LinkParser::Get().Parse({"find", "the", "forklift"});
  ASSERT_TRUE(s.has_value());
  EXPECT_TRUE(s->words[2].guessed);
  EXPECT_TRUE(s->IsNoun(2));
  EXPECT_FALSE(s->IsVerb(2));
}

TEST(LinkParser, NothingForEmptyOrOverlongInput) {
  EXPECT_FALSE(LinkParser::Get().Parse({}).has_value());
  EXPECT_FALSE(LinkParser::Get().Parse(Words(SyntaxOptions().max_words + 1, "crate")).has_value());
}

bool HasAlternative(const std::vector<LexicalAlternative>& alts, const Words& words) {
  return std::any_of(alts.begin(), alts.end(),
                     [&](const LexicalAlternative& a) { return a.words == words; });
}

int DepthOf(const std::vector<LexicalAlternative>& alts, const Words& words) {
  for (const LexicalAlternative& a : alts) {
    if (a.words == words) return a.depth;
  }
  return -1;
}

TEST(Lexicon, SynonymsOfWordsAndCompounds) {
  ASSERT_TRUE(Lexicon::Get().Available()) << "wordnet-base is not installed";
  const Lexicon& lex = Lexicon::Get();
  EXPECT_TRUE(HasAlternative(lex.Synonyms({"wastebin"}), {"trash", "can"}));
  EXPECT_TRUE(HasAlternative(lex.Synonyms({"tool", "chest"}), {"toolbox"}));
  EXPECT_TRUE(HasAlternative(lex.Synonyms({"cask"}), {"barrel"}));
  EXPECT_FALSE(HasAlternative(lex.Synonyms({"cask"}), {"cask"}));  // not itself
  EXPECT_TRUE(lex.Synonyms({"xyzzy"}).empty());
}

TEST(Lexicon, ASynonymSaysWhichSenseOfItsWordItShares) {
  ASSERT_TRUE(Lexicon::Get().Available());
  for (const LexicalAlternative& a : Lexicon::Get().Synonyms({"car"})) {
    // "car, auto, automobile, machine": the automobile is not what "machine" mostly means.
    if (a.words == Words{"machine"}) {
      EXPECT_GT(a.sense_rank, LexiconOptions().max_synonym_rank);
    }
    if (a.words == Words{"automobile"}) {
      EXPECT_EQ(a.sense_rank, 1);
    }
  }
  for (const LexicalAlternative& a : Lexicon::Get().Synonyms({"cask"})) {
    if (a.words == Words{"barrel"}) {  // barrel's 2nd sense (the 1st is the measure)
      EXPECT_GE(a.sense_rank, 1);
      EXPECT_LE(a.sense_rank, LexiconOptions().max_synonym_rank);
    }
  }
}

TEST(Lexicon, HypernymsNearestFirstToTheDepthLimit) {
  ASSERT_TRUE(Lexicon::Get().Available());
  const auto laptop = Lexicon::Get().Hypernyms({"laptop"});
  EXPECT_EQ(DepthOf(laptop, {"portable", "computer"}), 1);
  EXPECT_EQ(DepthOf(laptop, {"computer"}), 4);
  EXPECT_EQ(DepthOf(laptop, {"entity"}), -1);  // beyond max_hypernym_depth
  EXPECT_EQ(DepthOf(Lexicon::Get().Hypernyms({"crate"}), {"box"}), 1);
  // "washing machine" is a kind of white goods, not of "coffee machine".
  EXPECT_EQ(DepthOf(Lexicon::Get().Hypernyms({"washing", "machine"}), {"coffee", "machine"}), -1);
}

TEST(Lexicon, NounsAndBaseForms) {
  ASSERT_TRUE(Lexicon::Get().Available());
  EXPECT_TRUE(Lexicon::Get().IsNoun({"trash", "can"}));
  EXPECT_FALSE(Lexicon::Get().IsNoun({"red", "crate"}));
  EXPECT_EQ(Lexicon::Get().BaseForm("casks"), "cask");
  EXPECT_EQ(Lexicon::Get().BaseForm("boxes"), "box");
}

}  // namespace
}  // namespace reacq::planner
