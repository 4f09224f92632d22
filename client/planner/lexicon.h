// Lexical knowledge behind the name matching, from WordNet 3.0 (Debian's wordnet-base, read
// through libwordnet): the synonyms of a noun or noun compound ("wastebin" -> "trash can",
// "tool chest" -> "toolbox", "cask" -> "barrel"), its base form ("casks" -> "cask") and its
// hypernyms ("laptop" is a kind of "computer", 4 levels up). The grounding uses them as evidence
// with a score below an exact word match (grounding.cc), never as a certainty: the taught names
// stay the authority. Without the WordNet files every lookup is empty (Available() false) and
// the planner matches names as before. Thread-safe (libwordnet is not: one mutex).
#pragma once

#include <string>
#include <vector>

namespace reacq::planner {

struct LexiconOptions {
  // Noun senses of a word consulted for its synonyms (WordNet orders them by frequency).
  int max_synonym_senses = 4;
  // A synonym counts only in one of the common senses of the word it gives ("tank" is a storage
  // tank in its 2nd sense, "machine" a car only in its 4th).
  int max_synonym_rank = 2;
  // ... and for its hypernyms: the common senses only ("crate" the box, not the crateful).
  int max_hypernym_senses = 2;
  // Levels of hypernyms followed ("laptop" -> portable computer -> personal computer ->
  // digital computer -> computer is 4).
  int max_hypernym_depth = 4;
};

// A word or compound that a phrase may be replaced by, and how far it is from the phrase.
struct LexicalAlternative {
  std::vector<std::string> words;  // lower case, "trash can" as {"trash", "can"}
  int depth = 0;                   // 0: a synonym; n: a hypernym n levels up
  // Synonyms: where `words` ranks the meaning it shares with the phrase among its own noun
  // senses (1: its most common). "car" -> "machine" is machine's 4th sense (the automobile):
  // not what a name "coffee machine" means by "machine".
  int sense_rank = 0;
};

class Lexicon {
 public:
  // The process-wide lexicon, opened on first use.
  static const Lexicon& Get();

  bool Available() const { return available_; }
  const LexiconOptions& options() const { return options_; }

  // The nouns that mean the same as `phrase` (words joined as WordNet spells compounds), the
  // phrase itself excluded.
  std::vector<LexicalAlternative> Synonyms(const std::vector<std::string>& phrase) const;
  // What `phrase` is a kind of, nearest first, to max_hypernym_depth.
  std::vector<LexicalAlternative> Hypernyms(const std::vector<std::string>& phrase) const;
  // Whether WordNet knows `phrase` as a noun ("trash can", "washing machine").
  bool IsNoun(const std::vector<std::string>& phrase) const;
  // The base form of a noun ("casks" -> "cask", "boxes" -> "box"), or the word itself.
  std::string BaseForm(const std::string& noun) const;

 private:
  Lexicon();
  // The rank of synset `offset` among the noun senses of `lemma` (0: not one); the lock held.
  int SenseRankLocked(const char* lemma, long offset) const;
  bool available_ = false;
  LexiconOptions options_;
};

}  // namespace reacq::planner
