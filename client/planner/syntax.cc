#include "client/planner/syntax.h"

#include <link-grammar/link-includes.h>

#include <map>
#include <mutex>

namespace reacq::planner {
namespace {

std::mutex& ParserMutex() {
  static std::mutex mutex;
  return mutex;
}

// "pick.v" -> ("pick", "v"); "[the]" -> ("the", "") unlinked; "washing.n-u" -> "n-u".
SyntaxWord FromLinkWord(const char* text) {
  SyntaxWord w;
  std::string s(text);
  if (s.size() > 2 && s.front() == '[' && s.back() == ']') {
    w.linked = false;
    s = s.substr(1, s.size() - 2);
  }
  const size_t dot = s.rfind('.');
  if (dot != std::string::npos && dot > 0 && dot + 1 < s.size()) {
    w.tag = s.substr(dot + 1);
    s = s.substr(0, dot);
  }
  for (const char* mark : {"[?]", "[~]", "[!]"}) {
    const size_t at = s.find(mark);
    if (at != std::string::npos) {
      w.guessed = true;
      s.erase(at, 3);
    }
  }
  w.word = s;
  return w;
}

}  // namespace

const LinkParser& LinkParser::Get() {
  static const LinkParser parser;
  return parser;
}

LinkParser::LinkParser() {
  std::lock_guard<std::mutex> lock(ParserMutex());
  // The dictionary is UTF-8; without a UTF-8 locale in the environment Link Grammar sets
  // C.UTF-8 itself and says so on stderr, as it reports its other notes: keep them off the
  // planner's output (verbosity 0 covers the parses only).
  lg_error_set_handler([](lg_errinfo*, void*) {}, nullptr);
  Dictionary dict = dictionary_create_lang("en");
  if (dict == nullptr) return;
  Parse_Options opts = parse_options_create();
  parse_options_set_verbosity(opts, 0);
  parse_options_set_max_parse_time(opts, syntax_options_.max_parse_time_s);
  parse_options_set_linkage_limit(opts, 100);
  // The planner has its own typo tolerance (grounding.cc); the parser's spelling guesses only
  // cost time. A word it does not know is still guessed a part of speech ("pallet[?]").
  parse_options_set_spell_guess(opts, 0);
  dictionary_ = dict;
  options_ = opts;
}

std::optional<Syntax> LinkParser::Parse(const std::vector<std::string>& words) const {
  if (!Available() || words.empty() || words.size() > syntax_options_.max_words) {
    return std::nullopt;
  }
  std::string text;
  for (const std::string& w : words) text += (text.empty() ? "" : " ") + w;
  std::lock_guard<std::mutex> lock(ParserMutex());
  // The planner asks about the same words more than once per command (a clause as said and
  // without its politeness, a noun phrase test): the last parses are kept.
  static std::map<std::string, std::optional<Syntax>> cache;
  if (auto it = cache.find(text); it != cache.end()) return it->second;
  if (cache.size() >= 256) cache.clear();
  std::optional<Syntax> result = ParseLocked(text, words.size());
  cache[text] = result;
  return result;
}

std::optional<Syntax> LinkParser::ParseLocked(const std::string& text, size_t num_words) const {
  Parse_Options opts = static_cast<Parse_Options>(options_);
  Sentence sentence = sentence_create(text.c_str(), static_cast<Dictionary>(dictionary_));
  if (sentence == nullptr) return std::nullopt;
  parse_options_set_min_null_count(opts, 0);
  parse_options_set_max_null_count(opts, 0);
  int found = sentence_parse(sentence, opts);
  if (found <= 0) {
    // The fewest unlinked words that give a linkage, up to max_null_count.
    parse_options_set_min_null_count(opts, 1);
    parse_options_set_max_null_count(opts, syntax_options_.max_null_count);
    found = sentence_parse(sentence, opts);
  }
  std::optional<Syntax> result;
  if (found > 0) {
    Linkage linkage = linkage_create(0, sentence, opts);
    if (linkage != nullptr) {
      Syntax syntax;
      syntax.null_count = sentence_null_count(sentence);
      // Linkage words: LEFT-WALL, the words (Link Grammar may split one: then the mapping by
      // position is off and the parse is not used), RIGHT-WALL.
      const size_t n = static_cast<size_t>(linkage_get_num_words(linkage));
      std::vector<int> index(n, -1);
      int next = 0;
      for (size_t i = 0; i < n; ++i) {
        SyntaxWord w = FromLinkWord(linkage_get_word(linkage, static_cast<WordIdx>(i)));
        if (w.word == "LEFT-WALL" || w.word == "RIGHT-WALL") continue;
        index[i] = next++;
        syntax.words.push_back(w);
      }
      if (syntax.words.size() == num_words) {
        const size_t num_links = static_cast<size_t>(linkage_get_num_links(linkage));
        for (size_t k = 0; k < num_links; ++k) {
          const int l =
              index[static_cast<size_t>(linkage_get_link_lword(linkage, static_cast<LinkIdx>(k)))];
          const int r =
              index[static_cast<size_t>(linkage_get_link_rword(linkage, static_cast<LinkIdx>(k)))];
          if (l < 0 || r < 0) continue;
          syntax.links.push_back({l, r, linkage_get_link_label(linkage, static_cast<LinkIdx>(k))});
        }
        result = syntax;
      }
      linkage_delete(linkage);
    }
  }
  sentence_delete(sentence);
  return result;
}

}  // namespace reacq::planner
