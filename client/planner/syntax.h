// The syntax of a command from a real English parser: Link Grammar 5.12 (Debian's
// liblink-grammar5 with link-grammar-dictionaries-en), through its C API. A parse gives each
// word its part of speech as the dictionary tags it ("pick.v", "crate.n", "red.a", "up.r") and
// the links between words ("Os": verb -> object, "I": verb -> infinitive, as in "go pick up",
// "Mp": noun -> its prepositional phrase, "J": preposition -> its object, "Wa": a verbless
// fragment, "N": "not"). The planner (language.cc) reads the verbs, the verb chain and whether a
// stretch of words is a noun phrase from it. Without the dictionary (Available() false) Parse
// returns nothing and the planner keeps to its phrase tables. Thread-safe (one mutex: a
// Link Grammar dictionary is shared, sentences are not).
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace reacq::planner {

struct SyntaxOptions {
  // Link Grammar's own time limit per sentence (s); a command is a short sentence (< 5 ms).
  int max_parse_time_s = 1;
  // Words the parser may leave unlinked (null links) before giving up: a hurried command is
  // rarely a grammatical sentence.
  int max_null_count = 2;
  // Longer word sequences are not parsed (Parse returns nothing): commands are short, and the
  // parser's time grows fast with length when words must be left unlinked.
  size_t max_words = 12;
};

struct SyntaxWord {
  std::string word;    // as given, lower case
  std::string tag;     // the dictionary's subscript: "v", "n", "a", "r", "p", ... ("" none)
  bool linked = true;  // false: a null link (the parser skipped the word)
  // Not in the dictionary: the parser guessed its part of speech ("pallet[?].v"). Taken as a
  // noun: in a command, an unknown word is most likely part of a name.
  bool guessed = false;
};

struct SyntaxLink {
  int left = 0, right = 0;  // word indices (into Syntax::words, walls excluded)
  std::string label;        // "Os", "I*g", "Mp", ...
};

struct Syntax {
  std::vector<SyntaxWord> words;  // one per input word, in order
  std::vector<SyntaxLink> links;  // of the best linkage; links to the walls are left out
  int null_count = 0;             // words the best linkage leaves unlinked
  bool IsVerb(size_t i) const {   // a verb, or a gerund ("g")
    return i < words.size() && !words[i].guessed &&
           (words[i].tag.rfind("v", 0) == 0 || words[i].tag.rfind("g", 0) == 0);
  }
  bool IsNoun(size_t i) const {
    return i < words.size() && (words[i].guessed || words[i].tag.rfind("n", 0) == 0);
  }
};

class LinkParser {
 public:
  // The process-wide parser, its dictionary loaded on first use (about 0.2 s).
  static const LinkParser& Get();
  bool Available() const { return dictionary_ != nullptr; }
  // Parses `words` (already tokenised: "," and "." are words); nothing when the parser is not
  // available or finds no linkage within max_null_count unlinked words.
  std::optional<Syntax> Parse(const std::vector<std::string>& words) const;

 private:
  LinkParser();
  std::optional<Syntax> ParseLocked(const std::string& text, size_t num_words) const;
  void* dictionary_ = nullptr;  // a Link Grammar Dictionary
  void* options_ = nullptr;     // its Parse_Options
  SyntaxOptions syntax_options_;
};

}  // namespace reacq::planner
