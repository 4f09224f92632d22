#include "client/planner/language.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <set>
#include <sstream>

#include "client/planner/lexicon.h"
#include "client/planner/syntax.h"

namespace reacq::planner {
namespace {

using Words = std::vector<std::string>;

Words Split(const std::string& s) {
  Words words;
  std::istringstream in(s);
  std::string w;
  while (in >> w) words.push_back(w);
  return words;
}

std::string JoinWords(const Words& words, size_t begin, size_t end) {
  std::string s;
  for (size_t i = begin; i < end && i < words.size(); ++i) {
    if (!s.empty()) s += ' ';
    s += words[i];
  }
  return s;
}

std::string JoinWords(const Words& words) { return JoinWords(words, 0, words.size()); }

Words Slice(const Words& words, size_t begin, size_t end) {
  end = std::min(end, words.size());
  if (begin >= end) return {};
  return Words(words.begin() + static_cast<std::ptrdiff_t>(begin),
               words.begin() + static_cast<std::ptrdiff_t>(end));
}

bool StartsWith(const Words& words, size_t at, const Words& phrase) {
  if (phrase.empty() || at + phrase.size() > words.size()) return false;
  return std::equal(phrase.begin(), phrase.end(), words.begin() + static_cast<std::ptrdiff_t>(at));
}

bool Contains(const std::set<std::string>& set, const std::string& w) { return set.count(w) > 0; }

// Lower case; "," and "." kept as words (clause and phrase boundaries: ",", ":" -> ","; ".",
// "?", "!", ";" -> "."); other punctuation to spaces; contractions expanded ("don't" -> "do
// not", "where's" -> "where is").
Words Tokenize(std::string_view text) {
  std::string cleaned;
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (std::isalnum(c) || c == '\'' || c >= 0x80) {
      cleaned.push_back(static_cast<char>(std::tolower(c)));
    } else if (c == ',' || c == ':') {
      cleaned += " , ";
    } else if (c == '.' || c == '?' || c == '!' || c == ';') {
      cleaned += " . ";
    } else {
      cleaned.push_back(' ');
    }
  }
  static const std::map<std::string, Words> kWhole = {{"dont", {"do", "not"}},
                                                      {"don't", {"do", "not"}},
                                                      {"doesnt", {"does", "not"}},
                                                      {"isnt", {"is", "not"}},
                                                      {"arent", {"are", "not"}},
                                                      {"cant", {"can", "not"}},
                                                      {"can't", {"can", "not"}},
                                                      {"cannot", {"can", "not"}},
                                                      {"won't", {"will", "not"}},
                                                      {"wont", {"will", "not"}},
                                                      {"shouldnt", {"should", "not"}},
                                                      {"wheres", {"where", "is"}},
                                                      {"whats", {"what", "is"}},
                                                      {"thats", {"that", "is"}},
                                                      {"im", {"i", "am"}},
                                                      {"id", {"i", "would"}},
                                                      {"lets", {"let", "us"}},
                                                      {"let's", {"let", "us"}},
                                                      {"nevermind", {"never", "mind"}},
                                                      {"pickup", {"pick", "up"}},
                                                      {"infront", {"in", "front"}}};
  Words out;
  for (std::string w : Split(cleaned)) {
    auto whole = kWhole.find(w);
    // "the pickup truck" is a noun, "pickup the crate" a verb.
    static const std::set<std::string> kBeforeNouns = {"the",  "a",  "an",   "that",
                                                       "this", "my", "your", "our"};
    const bool noun = w == "pickup" && !out.empty() && Contains(kBeforeNouns, out.back());
    if (whole != kWhole.end() && !noun) {
      out.insert(out.end(), whole->second.begin(), whole->second.end());
      continue;
    }
    auto ends_with = [&w](const std::string& suffix) {
      return w.size() > suffix.size() &&
             w.compare(w.size() - suffix.size(), suffix.size(), suffix) == 0;
    };
    if (ends_with("n't")) {
      out.push_back(w.substr(0, w.size() - 3));
      out.push_back("not");
    } else if (ends_with("'s")) {
      const std::string base = w.substr(0, w.size() - 2);
      out.push_back(base);
      static const std::set<std::string> kIsContractions = {"where", "what", "who",   "how",
                                                            "that",  "it",   "there", "here"};
      if (Contains(kIsContractions, base)) out.push_back("is");
    } else if (ends_with("'re")) {
      out.push_back(w.substr(0, w.size() - 3));
      out.push_back("are");
    } else if (ends_with("'d")) {
      out.push_back(w.substr(0, w.size() - 2));
      out.push_back("would");
    } else if (ends_with("'ll")) {
      out.push_back(w.substr(0, w.size() - 3));
      out.push_back("will");
    } else if (ends_with("'m")) {
      out.push_back(w.substr(0, w.size() - 2));
      out.push_back("am");
    } else {
      w.erase(std::remove(w.begin(), w.end(), '\''), w.end());
      if (!w.empty()) out.push_back(w);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Verb templates.

struct Template {
  const char* pattern;  // literal words, X (object), Y (destination), PREP (a preposition)
  Action action;
};

// Tried in order: more specific phrasings before the general ones they would shadow.
const std::vector<Template>& Templates() {
  static const std::vector<Template> kTemplates = {
      // where is
      {"where is X at", Action::kWhereIs},
      {"whereabouts is X", Action::kWhereIs},
      {"where abouts is X", Action::kWhereIs},
      {"whereabouts are X", Action::kWhereIs},
      {"where did you leave X", Action::kWhereIs},
      {"have you come across X", Action::kWhereIs},
      {"have you got eyes on X", Action::kWhereIs},
      {"know where X is", Action::kWhereIs},
      {"which X", Action::kWhereIs},
      {"where did X go", Action::kWhereIs},
      {"where has X gone", Action::kWhereIs},
      {"where have X gone", Action::kWhereIs},
      {"where might X be", Action::kWhereIs},
      {"where could X be", Action::kWhereIs},
      {"where would X be", Action::kWhereIs},
      {"where is X", Action::kWhereIs},
      {"where are X", Action::kWhereIs},
      {"where was X", Action::kWhereIs},
      {"where were X", Action::kWhereIs},
      {"where did you last see X", Action::kWhereIs},
      {"where did you see X", Action::kWhereIs},
      {"where did you put X", Action::kWhereIs},
      {"where have you seen X", Action::kWhereIs},
      {"where can i find X", Action::kWhereIs},
      {"where do i find X", Action::kWhereIs},
      {"where would i find X", Action::kWhereIs},
      {"do you know where X is", Action::kWhereIs},
      {"do you know where X are", Action::kWhereIs},
      {"do you know where X was", Action::kWhereIs},
      {"tell me where X is", Action::kWhereIs},
      {"tell me where X are", Action::kWhereIs},
      {"show me where X is", Action::kWhereIs},
      {"have you seen X", Action::kWhereIs},
      {"have you spotted X", Action::kWhereIs},
      {"have you found X", Action::kWhereIs},
      {"did you see X", Action::kWhereIs},
      {"did you find X", Action::kWhereIs},
      {"did you spot X", Action::kWhereIs},
      {"have you noticed X", Action::kWhereIs},
      {"is X around", Action::kWhereIs},
      {"is X nearby", Action::kWhereIs},
      {"is X here", Action::kWhereIs},
      {"are X around", Action::kWhereIs},
      {"any idea where X is", Action::kWhereIs},
      {"any idea where X are", Action::kWhereIs},
      {"where did i leave X", Action::kWhereIs},
      {"where did i put X", Action::kWhereIs},
      {"do you see X", Action::kWhereIs},
      {"can you see X", Action::kWhereIs},
      {"see X", Action::kWhereIs},
      {"any sign of X", Action::kWhereIs},
      {"locate X", Action::kWhereIs},
      // go to
      {"take me to X", Action::kGoTo},
      {"go over to X", Action::kGoTo},
      {"go up to X", Action::kGoTo},
      {"go back to X", Action::kGoTo},
      {"go to X", Action::kGoTo},
      {"go near X", Action::kGoTo},
      {"go towards X", Action::kGoTo},
      {"go toward X", Action::kGoTo},
      {"go see X", Action::kGoTo},
      {"get to X", Action::kGoTo},
      {"drive up to X", Action::kGoTo},
      {"drive over to X", Action::kGoTo},
      {"drive to X", Action::kGoTo},
      {"drive towards X", Action::kGoTo},
      {"move to X", Action::kGoTo},
      {"move towards X", Action::kGoTo},
      {"move over to X", Action::kGoTo},
      {"navigate to X", Action::kGoTo},
      {"head over to X", Action::kGoTo},
      {"head down to X", Action::kGoTo},
      {"head up to X", Action::kGoTo},
      {"go down to X", Action::kGoTo},
      {"get over to X", Action::kGoTo},
      {"come over to X", Action::kGoTo},
      {"run over to X", Action::kGoTo},
      {"pop over to X", Action::kGoTo},
      {"nip over to X", Action::kGoTo},
      {"drive down to X", Action::kGoTo},
      {"make your way to X", Action::kGoTo},
      {"head back to X", Action::kGoTo},
      {"head to X", Action::kGoTo},
      {"head for X", Action::kGoTo},
      {"head towards X", Action::kGoTo},
      {"come back to X", Action::kGoTo},
      {"come to X", Action::kGoTo},
      {"return to X", Action::kGoTo},
      {"proceed to X", Action::kGoTo},
      {"roll over to X", Action::kGoTo},
      {"approach X", Action::kGoTo},
      {"go next to X", Action::kGoTo},
      {"go by X", Action::kGoTo},
      {"park next to X", Action::kGoTo},
      {"park by X", Action::kGoTo},
      {"park near X", Action::kGoTo},
      {"park at X", Action::kGoTo},
      {"wait for me at X", Action::kGoTo},
      {"wait for me by X", Action::kGoTo},
      {"wait at X", Action::kGoTo},
      {"wait by X", Action::kGoTo},
      {"wait next to X", Action::kGoTo},
      {"meet me at X", Action::kGoTo},
      {"visit X", Action::kGoTo},
      {"go fetch X", Action::kBring},
      {"retrieve X", Action::kBring},
      {"go bring X", Action::kBring},
      {"go find X", Action::kFind},
      // find
      {"look for X", Action::kFind},
      {"search for X", Action::kFind},
      {"find me X", Action::kFind},
      {"find X", Action::kFind},
      {"show me X", Action::kFind},
      {"is there X", Action::kFind},
      {"spot X", Action::kFind},
      {"look at X", Action::kFind},
      {"inspect X", Action::kFind},
      {"check on X", Action::kFind},
      {"go check on X", Action::kFind},
      // bring
      {"bring me X", Action::kBring},
      {"bring X to me", Action::kBring},
      {"bring X here", Action::kBring},
      {"bring X over here", Action::kBring},
      {"bring X back to Y", Action::kBring},
      {"bring X back", Action::kBring},
      {"bring X over to Y", Action::kBring},
      {"bring X to Y", Action::kBring},
      {"bring X", Action::kBring},
      {"fetch me X", Action::kBring},
      {"fetch X", Action::kBring},
      {"get me X", Action::kBring},
      {"go get me X", Action::kBring},
      {"give me X", Action::kBring},
      {"hand me X", Action::kBring},
      {"i need X at Y", Action::kBring},
      {"we need X at Y", Action::kBring},
      {"we will need X at Y", Action::kBring},
      {"i will need X at Y", Action::kBring},
      {"need X at Y", Action::kBring},
      {"i am gonna need X", Action::kBring},
      {"i am going to need X", Action::kBring},
      {"we are gonna need X", Action::kBring},
      {"we are going to need X", Action::kBring},
      {"i will need X", Action::kBring},
      {"we will need X", Action::kBring},
      {"need X", Action::kBring},
      {"i need X", Action::kBring},
      {"we need X", Action::kBring},
      {"i want X", Action::kBring},
      {"we want X", Action::kBring},
      {"i would like X", Action::kBring},
      {"deliver X to Y", Action::kBring},
      {"return X to Y", Action::kBring},
      {"carry X to Y", Action::kBring},
      {"take X over to Y", Action::kBring},
      {"take X to Y", Action::kBring},
      {"get X to Y", Action::kBring},
      // move
      {"move X over to Y", Action::kMove},
      {"move X to Y", Action::kMove},
      {"move X PREP Y", Action::kMove},
      {"move X", Action::kMove},
      {"push X to Y", Action::kMove},
      {"push X PREP Y", Action::kMove},
      {"push X", Action::kMove},
      {"shift X to Y", Action::kMove},
      {"shift X PREP Y", Action::kMove},
      {"shift X", Action::kMove},
      {"relocate X to Y", Action::kMove},
      {"relocate X PREP Y", Action::kMove},
      {"relocate X", Action::kMove},
      // put
      {"put down X PREP Y", Action::kPut},
      {"put X down PREP Y", Action::kPut},
      {"put X back PREP Y", Action::kPut},
      {"put X PREP Y", Action::kPut},
      {"place X PREP Y", Action::kPut},
      {"set down X PREP Y", Action::kPut},
      {"set X down PREP Y", Action::kPut},
      {"set X PREP Y", Action::kPut},
      {"drop off X PREP Y", Action::kPut},
      {"drop X off PREP Y", Action::kPut},
      {"drop X PREP Y", Action::kPut},
      {"load X PREP Y", Action::kPut},
      {"stack X PREP Y", Action::kPut},
      {"leave X PREP Y", Action::kPut},
      {"unload X PREP Y", Action::kPut},
      {"throw X PREP Y", Action::kPut},
      {"toss X PREP Y", Action::kPut},
      {"dump X PREP Y", Action::kPut},
      {"pop X PREP Y", Action::kPut},
      {"offload X PREP Y", Action::kPut},
      {"lift X onto Y", Action::kPut},
      {"lift X into Y", Action::kPut},
      {"lift X on to Y", Action::kPut},
      {"stick X PREP Y", Action::kPut},
      {"chuck X PREP Y", Action::kPut},
      {"shove X PREP Y", Action::kPut},
      {"bung X PREP Y", Action::kPut},
      {"put down X", Action::kPut},
      {"put X down", Action::kPut},
      {"set X down", Action::kPut},
      {"set down X", Action::kPut},
      {"drop X", Action::kPut},
      // pick up
      {"pick up X", Action::kPickUp},
      {"pick X up", Action::kPickUp},
      {"go get X", Action::kBring},  // go and fetch it
      {"go grab X", Action::kPickUp},
      {"grab X", Action::kPickUp},
      {"grasp X", Action::kPickUp},
      {"lift up X", Action::kPickUp},
      {"lift X", Action::kPickUp},
      {"collect X", Action::kPickUp},
      {"take X", Action::kPickUp},
      {"get X", Action::kPickUp},
      {"pick X", Action::kPickUp},
      {"unload X", Action::kPickUp},
      // Terse: "robot go forklift". Last, and not before a verb or a direction (ReadClause).
      {"go X", Action::kGoTo},
  };
  return kTemplates;
}

// Words that start a clause: the first word of every template, and of negations and stops.
const std::set<std::string>& ClauseStarters() {
  static const std::set<std::string> starters = [] {
    std::set<std::string> s;
    for (const Template& t : Templates()) s.insert(Split(t.pattern).front());
    for (const char* w :
         {"stop", "halt", "freeze", "abort", "cancel", "never", "do", "not", "wait", "stay"}) {
      s.insert(w);
    }
    return s;
  }();
  return starters;
}

// Where a put/move sends its object, longest first so that "on top of" wins over "on".
const std::vector<Words>& Prepositions() {
  static const std::vector<Words> kPreps = {{"on", "top", "of"},
                                            {"in", "front", "of"},
                                            {"to", "the", "left", "of"},
                                            {"to", "the", "right", "of"},
                                            {"next", "to"},
                                            {"close", "to"},
                                            {"onto"},
                                            {"into"},
                                            {"inside"},
                                            {"on"},
                                            {"in"},
                                            {"at"},
                                            {"beside"},
                                            {"by"},
                                            {"under"},
                                            {"behind"},
                                            {"near"},
                                            {"to"}};
  return kPreps;
}

struct Captures {
  size_t x_begin = 0, x_end = 0, y_begin = 0, y_end = 0, p_begin = 0, p_end = 0;
  bool has_y = false;
};

// Every way words[wi..] matches pattern[pi..] (variables take one word or more).
void MatchAll(const Words& pattern, size_t pi, const Words& words, size_t wi, Captures cap,
              std::vector<Captures>* out) {
  if (out->size() > 16) return;  // bounded: a handful of readings is all a clause can have
  if (pi == pattern.size()) {
    if (wi == words.size()) out->push_back(cap);
    return;
  }
  const std::string& tok = pattern[pi];
  if (tok == "X" || tok == "Y") {
    for (size_t end = wi + 1; end <= words.size(); ++end) {
      if (tok == "X") {
        cap.x_begin = wi;
        cap.x_end = end;
      } else {
        cap.y_begin = wi;
        cap.y_end = end;
        cap.has_y = true;
      }
      MatchAll(pattern, pi + 1, words, end, cap, out);
    }
    return;
  }
  if (tok == "PREP") {
    for (const Words& prep : Prepositions()) {
      if (StartsWith(words, wi, prep)) {
        cap.p_begin = wi;
        cap.p_end = wi + prep.size();
        MatchAll(pattern, pi + 1, words, wi + prep.size(), cap, out);
      }
    }
    return;
  }
  if (wi < words.size() && words[wi] == tok) MatchAll(pattern, pi + 1, words, wi + 1, cap, out);
}

// ---------------------------------------------------------------------------------------------
// Noun phrases.

const std::set<std::string>& EmptyHeadWords() {
  static const std::set<std::string> words = {
      "the",     "a",     "an",     "some",  "my",        "your",     "our",        "this",
      "that",    "these", "those",  "one",   "ones",      "thing",    "things",     "object",
      "objects", "item",  "items",  "stuff", "something", "anything", "everything", "whatever",
      "what",    "any",   "other",  "of",    "another",   "there",    "here",       "which",
      "is",      "are",   "please", ",",     "and",       "again",    "just"};
  return words;
}

bool IsPronounPhrase(const Words& words) {
  static const std::vector<Words> kPronouns = {{"it"},
                                               {"that"},
                                               {"this"},
                                               {"them"},
                                               {"those"},
                                               {"these"},
                                               {"this", "one"},
                                               {"that", "one"},
                                               {"the", "same"},
                                               {"the", "same", "one"},
                                               {"same", "one"},
                                               {"it", "again"},
                                               {"that", "thing"},
                                               {"this", "thing"},
                                               {"that", "one", "again"},
                                               {"the", "same", "thing"},
                                               {"that", "again"},
                                               {"the", "one", "you", "just", "picked", "up"}};
  return std::find(kPronouns.begin(), kPronouns.end(), words) != kPronouns.end();
}

struct RelationPhrase {
  Words words;
  Relation relation;
};

// Longest first.
const std::vector<RelationPhrase>& RelationPhrases() {
  static const std::vector<RelationPhrase> phrases = [] {
    std::vector<RelationPhrase> p = {
        {{"on", "the", "left", "hand", "side", "of"}, Relation::kLeftOf},
        {{"on", "the", "right", "hand", "side", "of"}, Relation::kRightOf},
        {{"on", "the", "left", "side", "of"}, Relation::kLeftOf},
        {{"on", "the", "right", "side", "of"}, Relation::kRightOf},
        {{"to", "the", "left", "side", "of"}, Relation::kLeftOf},
        {{"to", "the", "right", "side", "of"}, Relation::kRightOf},
        {{"to", "the", "left", "of"}, Relation::kLeftOf},
        {{"to", "the", "right", "of"}, Relation::kRightOf},
        {{"on", "the", "left", "of"}, Relation::kLeftOf},
        {{"on", "the", "right", "of"}, Relation::kRightOf},
        {{"at", "the", "left", "of"}, Relation::kLeftOf},
        {{"at", "the", "right", "of"}, Relation::kRightOf},
        {{"left", "of"}, Relation::kLeftOf},
        {{"right", "of"}, Relation::kRightOf},
        {{"in", "the", "front", "of"}, Relation::kInFrontOf},
        {{"in", "front", "of"}, Relation::kInFrontOf},
        {{"at", "the", "back", "of"}, Relation::kBehind},
        {{"in", "back", "of"}, Relation::kBehind},
        {{"behind"}, Relation::kBehind},
        {{"right", "next", "to"}, Relation::kNear},
        {{"right", "beside"}, Relation::kNear},
        {{"right", "by"}, Relation::kNear},
        {{"next", "to"}, Relation::kNear},
        {{"nxt", "to"}, Relation::kNear},
        {{"close", "to"}, Relation::kNear},
        {{"closest", "to"}, Relation::kNear},
        {{"nearest", "to"}, Relation::kNear},
        {{"near", "to"}, Relation::kNear},
        {{"adjacent", "to"}, Relation::kNear},
        {{"furthest", "away", "from"}, Relation::kNear},
        {{"farthest", "away", "from"}, Relation::kNear},
        {{"furthest", "from"}, Relation::kNear},
        {{"farthest", "from"}, Relation::kNear},
        {{"nearest"}, Relation::kNear},
        {{"closest"}, Relation::kNear},
        {{"near"}, Relation::kNear},
        {{"beside"}, Relation::kNear},
        {{"besides"}, Relation::kNear},
        {{"alongside"}, Relation::kNear},
        {{"by"}, Relation::kNear},
        {{"on", "top", "of"}, Relation::kOn},
        {{"on", "to", "of"}, Relation::kOn},
        {{"onto"}, Relation::kOn},
        {{"atop"}, Relation::kOn},
        {{"on"}, Relation::kOn},
        {{"underneath"}, Relation::kUnder},
        {{"beneath"}, Relation::kUnder},
        {{"under"}, Relation::kUnder},
        {{"below"}, Relation::kUnder},
        // Where it is now: "the tire off the red truck", "the bottle in the trash can".
        {{"off", "of"}, Relation::kNear},
        {{"off"}, Relation::kNear},
        {{"out", "of"}, Relation::kNear},
        {{"from"}, Relation::kNear},
        {{"inside"}, Relation::kNear},
        {{"in"}, Relation::kNear},
        {{"at"}, Relation::kNear},
    };
    return p;
  }();
  return phrases;
}

// "the barrel on the left": a relation among the alternatives, said at the end.
const std::vector<RelationPhrase>& AbsolutePhrases() {
  static const std::vector<RelationPhrase> phrases = {
      {{"on", "the", "far", "left"}, Relation::kLeftmost},
      {{"on", "the", "far", "right"}, Relation::kRightmost},
      {{"on", "the", "left"}, Relation::kLeftmost},
      {{"on", "the", "right"}, Relation::kRightmost},
      {{"to", "the", "left"}, Relation::kLeftmost},
      {{"to", "the", "right"}, Relation::kRightmost},
      {{"at", "the", "left"}, Relation::kLeftmost},
      {{"at", "the", "right"}, Relation::kRightmost},
      {{"on", "your", "left"}, Relation::kLeftmost},
      {{"on", "your", "right"}, Relation::kRightmost},
      {{"on", "the", "left", "side"}, Relation::kLeftmost},
      {{"on", "the", "right", "side"}, Relation::kRightmost},
  };
  return phrases;
}

// Words between the head and its relation that only introduce it ("the crate *that is* next to").
const std::set<std::string>& RelativeMarkers() {
  static const std::set<std::string> words = {
      "that",    "which",   "who",       "is",       "are",       "was",    "were",
      "sitting", "located", "standing",  "lying",    "placed",    "parked", "kept",
      "stored",  "just",    "whichever", "whatever", "currently", "now",    "right",
      "one",     "there",   "somewhere", "thats",    ",",         "the",    "stands",
      "sits",    "lies",    "you",       "saw",      "seen",      "left"};
  return words;
}

void TrimEdges(Words* words) {
  static const std::set<std::string> edge = {",", "and", "but", "."};
  while (!words->empty() && Contains(edge, words->front())) words->erase(words->begin());
  while (!words->empty() && Contains(edge, words->back())) words->pop_back();
}

// Words that only address the robot or soften the command ("bot", "please", "thanks").
bool IsOnlyPoliteness(const Words& words) {
  static const std::set<std::string> kWords = {
      "bot",   "robot",   "reacq", "hey",  "hi",     "hello", "ok",    "okay",   "please",
      "pls",   "so",      "well",  "um",   "uh",     "erm",   "buddy", "mate",   "computer",
      "there", "alright", "yo",    "no",   "yes",    "yeah",  "right", "and",    "then",
      "first", "now",     ",",     ".",    "thanks", "thank", "you",   "cheers", "ta",
      "great", "sorry",   "oh",    "good", "very",   "much"};
  return std::all_of(words.begin(), words.end(),
                     [](const std::string& w) { return kWords.count(w) > 0; });
}

bool HasNamingWord(const Words& words) {
  return std::any_of(words.begin(), words.end(),
                     [](const std::string& w) { return !Contains(EmptyHeadWords(), w); });
}

NounPhrase ParseNp(Words words, int depth);

// Splits "the pallet, not the wood pallet" into the positive part and the excluded ones.
void SplitExclusions(Words* words, std::vector<Words>* excluded) {
  // Leading "not X but Y" / "not X, Y" / "not X".
  if (!words->empty() && words->front() == "not") {
    for (size_t i = 1; i < words->size(); ++i) {
      if ((*words)[i] == "but" || (*words)[i] == ",") {
        excluded->push_back(Slice(*words, 1, i));
        *words = Slice(*words, i + 1, words->size());
        return;
      }
    }
    excluded->push_back(Slice(*words, 1, words->size()));
    words->clear();
    return;
  }
  static const std::vector<Words> kMarkers = {{",", "but", "not"},
                                              {"but", "not"},
                                              {",", "not"},
                                              {"and", "not"},
                                              {"not"},
                                              {"except", "for"},
                                              {"except"},
                                              {"other", "than"},
                                              {"apart", "from"},
                                              {"excluding"},
                                              {"rather", "than"},
                                              {"instead", "of"},
                                              {"but"}};
  for (size_t i = 1; i < words->size(); ++i) {
    for (const Words& m : kMarkers) {
      if (!StartsWith(*words, i, m)) continue;
      Words rest = Slice(*words, i + m.size(), words->size());
      // "the crate that is not next to the generator": a negated relation, not an exclusion.
      bool relation_follows = false;
      for (const RelationPhrase& r : RelationPhrases()) {
        if (StartsWith(rest, 0, r.words)) relation_follows = true;
      }
      if (m.back() == "not" && relation_follows) continue;
      if (m == Words{"but"} && (rest.empty() || rest.front() != "not")) continue;
      Words positive = Slice(*words, 0, i);
      // "that is not the red one" -> drop the relative pronoun left on the positive side.
      static const std::set<std::string> kTail = {"that", "which", "is", "are", ",", "one"};
      while (positive.size() > 1 && Contains(kTail, positive.back())) positive.pop_back();
      // Several excluded: "not the red one or the blue one".
      Words current;
      for (const std::string& w : rest) {
        if (w == "or" || w == "nor" || w == "and" || w == ",") {
          if (HasNamingWord(current)) excluded->push_back(current);
          current.clear();
        } else {
          current.push_back(w);
        }
      }
      if (HasNamingWord(current)) excluded->push_back(current);
      *words = positive;
      return;
    }
  }
}

// Corrections, one table: what a speaker says to replace what came before ("no", "sorry", "I
// mean", ...), and where each may stand: as a clause of its own ("pick up the red crate. no.
// the engine crate."), opening a clause ("no, pick up the engine crate"), or inside a noun
// phrase ("the red crate, no, the engine crate").
struct CorrectionTable {
  std::vector<Words> clauses, openers, in_noun_phrase;
};

const CorrectionTable& Corrections() {
  struct Row {
    Words words;
    bool clause, opener, in_noun_phrase;  // where it stands ("," after it: see below)
  };
  // opener: followed by "," ("no, pick up ..."), except the "I mean" kind, which needs none;
  // in a noun phrase: as written (commas included).
  static const std::vector<Row> kRows = {
      {{"no"}, true, true, false},
      {{"no", "no"}, true, true, false},
      {{"no", ",", "no"}, false, true, false},
      {{"sorry"}, true, true, true},
      {{"no", "sorry"}, true, true, false},
      {{"actually"}, true, true, true},
      {{"i", "mean"}, true, true, true},
      {{"i", "meant"}, true, true, true},
      {{"wait", "no"}, true, false, false},
      {{"no", "wait"}, true, true, false},
      {{"oh", "no"}, true, false, false},
      {{"no", "wait", "no"}, true, false, false},
      {{"scratch", "that"}, true, true, false},
      {{"correction"}, true, true, false},
      {{"not", "that", "one"}, true, false, false},
      {{"or", "rather"}, false, false, true},
      {{",", "no", ","}, false, false, true},
      {{"no", ","}, false, false, true},
      {{",", "no"}, false, false, true},
  };
  static const CorrectionTable table = [] {
    CorrectionTable t;
    for (const Row& r : kRows) {
      if (r.clause) t.clauses.push_back(r.words);
      if (r.opener) {
        Words opener = r.words;
        const bool says_what_follows = r.words.front() == "i";  // "i mean X"
        if (!says_what_follows) opener.push_back(",");
        t.openers.push_back(opener);
      }
      if (r.in_noun_phrase) t.in_noun_phrase.push_back(r.words);
    }
    // Longest first: "no, no, pick up X" loses both.
    for (std::vector<Words>* list : {&t.clauses, &t.openers, &t.in_noun_phrase}) {
      std::stable_sort(list->begin(), list->end(),
                       [](const Words& a, const Words& b) { return a.size() > b.size(); });
    }
    return t;
  }();
  return table;
}

NounPhrase ParseNp(Words words, int depth) {
  NounPhrase np;
  TrimEdges(&words);
  // What a thing holds names it: "the crate with the engine in it", "the box that has the
  // engine inside" are "the engine crate" (the "it" is the head itself, not a landmark).
  static const std::vector<Words> kHoldsSuffixes = {{"in", "it"}, {"inside", "it"}, {"inside"}};
  static const std::set<std::string> kHolds = {"with", "has", "holding", "containing", "having"};
  for (const Words& suffix : kHoldsSuffixes) {
    if (words.size() <= suffix.size() + 2 ||
        !StartsWith(words, words.size() - suffix.size(), suffix)) {
      continue;
    }
    const auto holds = std::find_if(words.begin(), words.end(),
                                    [](const std::string& w) { return Contains(kHolds, w); });
    if (holds == words.end() || holds == words.begin()) continue;
    Words head(words.begin(), holds);
    if (!head.empty() && head.back() == "that") head.pop_back();
    Words contents(holds + 1, words.end() - static_cast<std::ptrdiff_t>(suffix.size()));
    static const std::set<std::string> kArticles = {"the", "a", "an", "some"};
    while (!contents.empty() && Contains(kArticles, contents.front())) {
      contents.erase(contents.begin());
    }
    if (head.empty() || contents.empty()) break;
    // "the crate" + "engine" -> "the engine crate": the contents before the head noun.
    Words named;
    size_t article = Contains(kArticles, head.front()) ? 1 : 0;
    named.insert(named.end(), head.begin(), head.begin() + static_cast<std::ptrdiff_t>(article));
    named.insert(named.end(), contents.begin(), contents.end());
    named.insert(named.end(), head.begin() + static_cast<std::ptrdiff_t>(article), head.end());
    words = named;
    break;
  }
  // A correction replaces what came before: "the red crate, no, the engine crate".
  for (size_t i = words.size(); i-- > 1;) {
    bool found = false;
    for (const Words& m : Corrections().in_noun_phrase) {
      if (StartsWith(words, i, m) && i + m.size() < words.size()) {
        // "the crate, no, the red one": the red crate.
        std::string noun;
        for (size_t j = 0; j < i; ++j) {
          if (!Contains(EmptyHeadWords(), words[j])) noun = words[j];
        }
        Words after = Slice(words, i + m.size(), words.size());
        for (std::string& w : after) {
          if (w == "one" && !noun.empty()) w = noun;
        }
        words = after;
        found = true;
        break;
      }
    }
    if (found) break;
  }
  TrimEdges(&words);
  // "to its left" -> "to the left of it".
  for (size_t i = 0; i + 2 < words.size(); ++i) {
    if ((words[i] == "to" || words[i] == "on" || words[i] == "at") && words[i + 1] == "its" &&
        (words[i + 2] == "left" || words[i + 2] == "right")) {
      size_t end = i + 3;
      if (end < words.size() && words[end] == "side") ++end;
      Words rewritten = Slice(words, 0, i);
      for (const std::string& w : Words{"to", "the", words[i + 2], "of", "it"}) {
        rewritten.push_back(w);
      }
      const Words rest = Slice(words, end, words.size());
      rewritten.insert(rewritten.end(), rest.begin(), rest.end());
      words = rewritten;
      break;
    }
  }
  // "the nearest fire extinguisher": nearest to the robot, whose position is not known here;
  // the word then picks nothing out.
  for (size_t i = 0; i < words.size(); ++i) {
    if ((words[i] == "nearest" || words[i] == "closest") &&
        (i + 1 >= words.size() || words[i + 1] != "to") && !HasNamingWord(Slice(words, 0, i))) {
      // "the closest crate to the generator" is "the crate closest to the generator".
      const std::string superlative = words[i];
      words.erase(words.begin() + static_cast<std::ptrdiff_t>(i));
      for (size_t j = i; j < words.size(); ++j) {
        if (words[j] == "to") {
          words.insert(words.begin() + static_cast<std::ptrdiff_t>(j), superlative);
          break;
        }
      }
      break;
    }
  }
  std::vector<Words> excluded;
  SplitExclusions(&words, &excluded);
  TrimEdges(&words);
  // "the generator or the washing machine": either, so a question.
  for (size_t i = 1; i + 1 < words.size(); ++i) {
    if (words[i] != "or" || !HasNamingWord(Slice(words, 0, i))) continue;
    std::vector<Words> parts;
    Words current;
    for (const std::string& w : words) {
      if (w == "or" && HasNamingWord(current)) {
        parts.push_back(current);
        current.clear();
      } else {
        current.push_back(w);
      }
    }
    parts.push_back(current);
    for (const Words& part : parts) np.alternatives.push_back(ParseNp(part, depth + 1));
    np.text = JoinWords(words);
    for (const Words& ex : excluded) np.excluded.push_back(ParseNp(ex, depth + 1));
    return np;
  }

  // A relation with a landmark: the first relation phrase after the head.
  Words head = words;
  if (depth < 4) {
    for (size_t i = 0; i < words.size() && np.relation == Relation::kNone; ++i) {
      for (const RelationPhrase& r : RelationPhrases()) {
        if (!StartsWith(words, i, r.words)) continue;
        Words landmark = Slice(words, i + r.words.size(), words.size());
        TrimEdges(&landmark);
        if (landmark.empty()) break;  // "on the left" and such: below
        if (!HasNamingWord(landmark) && !IsPronounPhrase(landmark)) {
          // "from there", "over here": says nothing about which object.
          words = Slice(words, 0, i);
          head = words;
          break;
        }
        bool absolute = false;
        for (const RelationPhrase& a : AbsolutePhrases()) {
          if (StartsWith(words, i, a.words) && i + a.words.size() == words.size()) absolute = true;
        }
        if (absolute) break;
        head = Slice(words, 0, i);
        while (!head.empty() &&
               (Contains(RelativeMarkers(), head.back()) || head.back() == "not")) {
          if (head.back() == "not") np.relation_negated = true;
          head.pop_back();
        }
        np.relation = r.relation;
        np.relation_words = JoinWords(r.words);
        np.superlative = r.words.front() == "closest" || r.words.front() == "nearest" ||
                         r.words.front() == "furthest" || r.words.front() == "farthest";
        np.superlative_far = r.words.front() == "furthest" || r.words.front() == "farthest";
        // "the barrel to the right of the blue one": the blue barrel.
        std::string noun;
        for (const std::string& w : head) {
          if (!Contains(EmptyHeadWords(), w) && !Contains(RelativeMarkers(), w)) noun = w;
        }
        for (std::string& w : landmark) {
          if (w == "one" && !noun.empty() && HasNamingWord(landmark)) w = noun;
        }
        np.landmark.push_back(ParseNp(landmark, depth + 1));
        break;
      }
    }
  }
  if (np.relation == Relation::kNone) {
    for (const RelationPhrase& a : AbsolutePhrases()) {
      if (head.size() >= a.words.size() &&
          StartsWith(head, head.size() - a.words.size(), a.words)) {
        np.relation = a.relation;
        np.relation_words = JoinWords(a.words);
        head.resize(head.size() - a.words.size());
        while (!head.empty() && Contains(RelativeMarkers(), head.back()) && head.back() != "left")
          head.pop_back();
        break;
      }
    }
  }
  if (np.relation == Relation::kNone) {
    // "the left barrel", "the rightmost crate".
    for (size_t i = 0; i < head.size(); ++i) {
      const std::string& w = head[i];
      if (w == "left" || w == "leftmost") np.relation = Relation::kLeftmost;
      if (w == "right" || w == "rightmost") np.relation = Relation::kRightmost;
      if (np.relation != Relation::kNone) {
        np.relation_words = w;
        np.text_with_side = JoinWords(head);
        head.erase(head.begin() + static_cast<std::ptrdiff_t>(i));
        break;
      }
    }
  }
  TrimEdges(&head);
  np.pronoun = IsPronounPhrase(head) && np.relation == Relation::kNone;
  static const std::vector<Words> kPlural = {
      {"them"},         {"those"},      {"these"}, {"both", "of", "them"}, {"all", "of", "them"},
      {"them", "both"}, {"them", "all"}};
  if (std::find(kPlural.begin(), kPlural.end(), head) != kPlural.end()) {
    np.pronoun = true;
    np.plural = true;
  }
  np.text = JoinWords(head);
  np.empty_head = !np.pronoun && !HasNamingWord(head);

  // Elided heads in exclusions: "the crate but not the red one" excludes the red crate.
  std::string head_noun;
  for (auto it = head.rbegin(); it != head.rend(); ++it) {
    if (!Contains(EmptyHeadWords(), *it)) {
      head_noun = *it;
      break;
    }
  }
  for (Words ex : excluded) {
    bool elided = false;
    for (std::string& w : ex) {
      if ((w == "one" || w == "ones") && !head_noun.empty()) {
        w = head_noun;
        elided = true;
      }
    }
    if (!elided && !head_noun.empty() && ex.size() <= 2 && !HasNamingWord(ex)) continue;
    // "the crate that isn't red": an attribute alone excludes the red crate.
    static const std::set<std::string> kAttributes = {
        "red",   "blue",   "green",   "yellow", "black", "white", "orange", "gray",   "grey",
        "brown", "purple", "pink",    "silver", "big",   "small", "large",  "little", "wooden",
        "wood",  "metal",  "plastic", "empty",  "full",  "new",   "old"};
    Words content;
    for (const std::string& w : ex) {
      if (!Contains(EmptyHeadWords(), w)) content.push_back(w);
    }
    if (!elided && !head_noun.empty() && content.size() == 1 && Contains(kAttributes, content[0])) {
      ex.push_back(head_noun);
    }
    np.excluded.push_back(ParseNp(ex, depth + 1));
  }
  return np;
}

// A noun phrase names something when it has a naming word, is a pronoun, or picks one out by
// a relation or an exclusion ("the one next to the generator").
bool NamesSomething(const NounPhrase& np) {
  return !np.unsupported.empty() || !np.alternatives.empty() || np.pronoun || !np.empty_head ||
         np.relation != Relation::kNone || !np.excluded.empty();
}

// "the tire pallet and the spare tire" -> two noun phrases.
std::vector<NounPhrase> ParseNpList(const Words& words) {
  for (const std::string& w : words) {
    if (w == "between" || w == "among" || w == "amongst") {
      NounPhrase np = ParseNp(words, 0);
      np.unsupported = w;
      return {np};
    }
  }
  std::vector<Words> parts;
  Words current;
  for (size_t i = 0; i < words.size(); ++i) {
    const bool and_here =
        words[i] == "and" || (words[i] == "," && i + 1 < words.size() && words[i + 1] == "and");
    if (and_here && HasNamingWord(current)) {
      // Not when the rest is an exclusion or a relation ends the phrase ("and not the red").
      if (i + 1 < words.size() && words[i + 1] == "not") {
        current.push_back(words[i]);
        continue;
      }
      parts.push_back(current);
      current.clear();
      if (words[i] == ",") ++i;
      continue;
    }
    current.push_back(words[i]);
  }
  parts.push_back(current);
  std::vector<NounPhrase> out;
  for (const Words& p : parts) out.push_back(ParseNp(p, 0));
  return out;
}

// ---------------------------------------------------------------------------------------------
// Clauses.

// Politeness, vocatives and sequencing around the clause proper.
void StripPoliteness(Words* words) {
  static const std::vector<Words> kPrefixes = {{"i", "would", "like", "you", "to"},
                                               {"i", "would", "like", "to"},
                                               {"i", "want", "you", "to"},
                                               {"i", "need", "you", "to"},
                                               {"we", "need", "you", "to"},
                                               {"i", "want", "to"},
                                               {"you", "need", "to"},
                                               {"you", "should"},
                                               {"you", "must"},
                                               {"would", "you", "mind"},
                                               {"do", "you", "mind"},
                                               {"could", "you", "kindly"},
                                               {"can", "you", "please"},
                                               {"could", "you", "please"},
                                               {"would", "you", "please"},
                                               {"will", "you", "please"},
                                               {"would", "you", "be", "able", "to"},
                                               {"if", "you", "could"},
                                               {"if", "you", "can"},
                                               {"when", "you", "get", "a", "chance"},
                                               {"when", "you", "have", "a", "moment"},
                                               {"when", "you", "have", "a", "minute"},
                                               {"would", "it", "be", "possible", "to"},
                                               {"is", "it", "possible", "to"},
                                               {"i", "was", "wondering", "if", "you", "could"},
                                               {"i", "wonder", "if", "you", "could"},
                                               {"it", "would", "be", "great", "if", "you", "could"},
                                               {"it", "would", "be", "great", "if", "you"},
                                               {"do", "you", "happen", "to"},
                                               {"i", "would", "love", "it", "if", "you"},
                                               {"any", "chance", "you", "could"},
                                               {"are", "you", "able", "to"},
                                               {"can", "you"},
                                               {"could", "you"},
                                               {"would", "you"},
                                               {"will", "you"},
                                               {"can", "u"},
                                               {"could", "u"},
                                               {"go", "ahead", "and"},
                                               {"go", "and"},
                                               {"try", "to"},
                                               {"let", "us"},
                                               {"please"},
                                               {"pls"},
                                               {"plz"},
                                               {"kindly"},
                                               {"hey", "there"},
                                               {"hi", "there"},
                                               {"hello", "there"},
                                               {"hey"},
                                               {"hi"},
                                               {"hello"},
                                               {"yo"},
                                               {"ok"},
                                               {"okay"},
                                               {"alright"},
                                               {"well"},
                                               {"um"},
                                               {"uh"},
                                               {"erm"},
                                               {"so"},
                                               {"now"},
                                               {"then"},
                                               {"and"},
                                               {"but"},
                                               {"also"},
                                               {"first"},
                                               {"firstly"},
                                               {"finally"},
                                               {"lastly"},
                                               {"after", "that"},
                                               {"afterwards"},
                                               {"just"},
                                               {"you"},
                                               {"to"},
                                               {"carefully"},
                                               {"slowly"},
                                               {"gently"},
                                               {"safely"},
                                               {"no", "wait"},
                                               {"no"},
                                               {"actually"},
                                               {"oh"},
                                               {"wait", ","},
                                               {"quickly"},
                                               {"right", ","},
                                               {"bot"},
                                               {"robot"},
                                               {"reacq"},
                                               {"buddy"},
                                               {"mate"},
                                               {"computer"},
                                               {","}};
  static const std::vector<Words> kSuffixes = {{"thank", "you", "very", "much"},
                                               {"that", "would", "be", "great"},
                                               {"that", "would", "be", "good"},
                                               {"if", "you", "would"},
                                               {"thank", "you"},
                                               {"right", "now"},
                                               {"for", "me"},
                                               {"if", "you", "can"},
                                               {"when", "you", "can"},
                                               {"if", "possible"},
                                               {"over", "here"},
                                               {"will", "you"},
                                               {"would", "you"},
                                               {"please"},
                                               {"pls"},
                                               {"plz"},
                                               {"now"},
                                               {"quickly"},
                                               {"thanks"},
                                               {"cheers"},
                                               {"ta"},
                                               {"mate"},
                                               {"asap"},
                                               {"immediately"},
                                               {"robot"},
                                               {"bot"},
                                               {"anywhere"},
                                               {"again"},
                                               {"here"},
                                               {"yet"},
                                               {"lately"},
                                               {"recently"},
                                               {"today"},
                                               {"ok"},
                                               {"okay"},
                                               {"instead"},
                                               {"first"},
                                               {"carefully"},
                                               {"gently"},
                                               {"slowly"},
                                               {","},
                                               {"."}};
  bool changed = true;
  while (changed && !words->empty()) {
    changed = false;
    for (const Words& p : kPrefixes) {
      if (words->size() > p.size() && StartsWith(*words, 0, p)) {
        words->erase(words->begin(), words->begin() + static_cast<std::ptrdiff_t>(p.size()));
        changed = true;
        break;
      }
    }
    for (const Words& s : kSuffixes) {
      if (words->size() > s.size() && StartsWith(*words, words->size() - s.size(), s)) {
        words->resize(words->size() - s.size());
        changed = true;
        break;
      }
    }
  }
  if (!words->empty() && (words->back() == "," || words->back() == ".")) words->pop_back();
}

// "picking up" -> "pick up", "pik" -> "pick": the first word of a clause.
void NormalizeVerb(Words* words) {
  if (words->empty()) return;
  static const std::map<std::string, std::string> kForms = {
      {"picking", "pick"},       {"going", "go"},
      {"bringing", "bring"},     {"fetching", "fetch"},
      {"moving", "move"},        {"grabbing", "grab"},
      {"getting", "get"},        {"putting", "put"},
      {"taking", "take"},        {"finding", "find"},
      {"heading", "head"},       {"driving", "drive"},
      {"looking", "look"},       {"placing", "place"},
      {"dropping", "drop"},      {"stopping", "stop"},
      {"lifting", "lift"},       {"carrying", "carry"},
      {"locating", "locate"},    {"navigating", "navigate"},
      {"searching", "search"},   {"collecting", "collect"},
      {"delivering", "deliver"}, {"pushing", "push"},
      {"shifting", "shift"},     {"brought", "bring"},
      {"picked", "pick"},        {"moved", "move"},
      {"took", "take"},          {"fetched", "fetch"},
      {"grabbed", "grab"},       {"went", "go"},
      {"found", "find"},         {"located", "locate"},
      {"pik", "pick"},           {"pikc", "pick"},
      {"pcik", "pick"},          {"pic", "pick"},
      {"grap", "grab"},          {"brign", "bring"},
      {"brng", "bring"},         {"fecth", "fetch"},
      {"dirve", "drive"},        {"mvoe", "move"},
      {"mov", "move"},           {"stpo", "stop"},
      {"sotp", "stop"},          {"goto", "go"},
      {"bringme", "bring"},      {"nagivate", "navigate"},
      {"navigte", "navigate"},   {"wher", "where"},
      {"were", "where"},         {"whre", "where"},
      {"fnd", "find"},           {"locat", "locate"},
      {"pick-up", "pick"}};
  auto it = kForms.find(words->front());
  if (it != kForms.end()) {
    // "were" is a verb too ("were you ..."): only as "where" when "is/are" does not follow.
    words->front() = it->second;
  }
  if (words->front() == "go" && words->size() > 1 && (*words)[1] == "too") (*words)[1] = "to";
}

bool IsStop(const Words& words) {
  // "halt halt", "stop stop", "whoa whoa wait".
  static const std::set<std::string> kStopWords = {"stop", "halt", "freeze", "whoa", "woah"};
  if (!words.empty() &&
      std::all_of(words.begin(), words.end(),
                  [](const std::string& w) { return kStopWords.count(w) > 0 || w == "wait"; }) &&
      kStopWords.count(words.front())) {
    return true;
  }
  // "stop the robot", "stop picking up the crate", "stop moving now".
  if (words.size() >= 2 && words[0] == "stop") {
    const std::string& w = words[1];
    if (w.size() > 4 && w.compare(w.size() - 3, 3, "ing") == 0) return true;
    if (words == Words{"stop", "the", "robot"} || words == Words{"stop", "robot"} ||
        words == Words{"stop", "the"}) {
      return true;
    }
  }
  static const std::vector<Words> kStops = {{"stop"},
                                            {"halt"},
                                            {"freeze"},
                                            {"abort"},
                                            {"cancel"},
                                            {"cancel", "that"},
                                            {"never", "mind"},
                                            {"forget", "it"},
                                            {"stop", "moving"},
                                            {"stop", "everything"},
                                            {"stop", "it"},
                                            {"stop", "stop"},
                                            {"stop", "stop", "stop"},
                                            {"emergency", "stop"},
                                            {"hold", "on"},
                                            {"stop", "right", "there"},
                                            {"wait", "there"},
                                            {"wait", "here"},
                                            {"stay", "there"},
                                            {"stay", "here"},
                                            {"wait"},
                                            {"stop", "what", "you", "are", "doing"},
                                            {"stop", "that"},
                                            {"cancel", "everything"},
                                            {"abort", "mission"},
                                            {"stop", "there"},
                                            {"stay", "put"},
                                            {"don", "t", "move"},
                                            {"do", "not", "move"},
                                            {"stand", "still"},
                                            {"halt", "immediately"},
                                            {"whoa"},
                                            {"woah"}};
  return std::find(kStops.begin(), kStops.end(), words) != kStops.end();
}

struct Segment {
  Words words;
};

// Cuts the command into clauses: at ".", "then", "and then", "after that", and at "and", ",",
// "but" when a verb follows.
std::vector<Words> SplitClauses(const Words& words) {
  std::vector<Words> strong;
  Words current;
  auto flush = [&](std::vector<Words>* out) {
    TrimEdges(&current);
    if (!current.empty()) out->push_back(current);
    current.clear();
  };
  for (size_t i = 0; i < words.size(); ++i) {
    const std::string& w = words[i];
    // "X before Y-ing", "after you X, Y": a new clause, marked for ordering.
    if ((w == "before" || w == "after" || w == "once") &&
        !StartsWith(words, i, {"after", "that"}) && !StartsWith(words, i, {"once", "done"})) {
      Words rest = Slice(words, i + 1, words.size());
      static const std::set<std::string> kSubjects = {"you",    "i",   "we",    "have",
                                                      "having", "are", "youve", "you've"};
      while (!rest.empty() && Contains(kSubjects, rest.front())) rest.erase(rest.begin());
      NormalizeVerb(&rest);
      if (!rest.empty() && Contains(ClauseStarters(), rest.front())) {
        flush(&strong);
        current.push_back(w == "before" ? "<before>" : "<after>");
        size_t skip = i + 1;
        while (skip < words.size() && Contains(kSubjects, words[skip])) ++skip;
        i = skip - 1;
        continue;
      }
    }
    if (w == "." || w == "then" || w == "afterwards" || w == "afterward" ||
        StartsWith(words, i, {"after", "that"}) || StartsWith(words, i, {"and", "after"}) ||
        StartsWith(words, i, {"once", "done"})) {
      flush(&strong);
      if (StartsWith(words, i, {"after", "that"}) || StartsWith(words, i, {"once", "done"})) ++i;
      continue;
    }
    current.push_back(w);
  }
  flush(&strong);

  std::vector<Words> clauses;
  for (const Words& seg : strong) {
    for (size_t i = 0; i < seg.size(); ++i) {
      const std::string& w = seg[i];
      const bool joint = (w == "and" || w == "," || w == "but" || w == "also") && i > 0;
      if (joint) {
        Words rest = Slice(seg, i + 1, seg.size());
        TrimEdges(&rest);
        Words stripped = rest;
        StripPoliteness(&stripped);
        NormalizeVerb(&stripped);
        const bool verb = !stripped.empty() && Contains(ClauseStarters(), stripped.front()) &&
                          // "and not the red one" is an exclusion, "do not" a negated clause
                          !(stripped.front() == "not" && rest.front() == "not") &&
                          // "and then" is handled above; "and the" is a list of objects
                          !(stripped.front() == "do" && stripped.size() > 1 &&
                            stripped[1] != "not" && stripped[1] != "you");
        const bool lead_in = current == Words{"go", "ahead"} || current == Words{"go"} ||
                             current == Words{"come", "on"};
        if (verb && HasNamingWord(current) && !IsOnlyPoliteness(current) && !lead_in) {
          flush(&clauses);
          continue;
        }
      }
      current.push_back(w);
    }
    flush(&clauses);
  }
  return clauses;
}

// "the pallet next" (from "bring the pallet next to the generator to ...") is a cut in the
// middle of a relation, not a noun phrase.
bool EndsDangling(const Words& words) {
  static const std::set<std::string> kWords = {
      "next", "close", "adjacent", "front", "top", "closest", "nearest", "in",
      "of",   "on",    "by",       "the",   "to",  "near",    "at",      "from"};
  return !words.empty() && Contains(kWords, words.back());
}

// "need [to go to the forklift]": a verb inside what should be a noun phrase.
bool HoldsAVerb(const Words& words) {
  static const std::set<std::string> kVerbs = {"go",       "pick",  "bring",   "fetch",
                                               "move",     "put",   "grab",    "find",
                                               "navigate", "carry", "deliver", "to"};
  if (!words.empty() && words.front() == "to") return true;
  for (size_t i = 0; i < words.size(); ++i) {
    if (words[i] != "to" && Contains(kVerbs, words[i])) return true;
  }
  return false;
}

std::vector<Clause> ReadClause(const Words& words, bool negated, std::string* error) {
  std::vector<Clause> readings;
  if (IsStop(words)) {
    Clause c;
    c.action = Action::kStop;
    c.verb = JoinWords(words);
    c.negated = negated;
    readings.push_back(c);
    return readings;
  }
  const auto& templates = Templates();
  for (size_t t = 0; t < templates.size(); ++t) {
    const Words pattern = Split(templates[t].pattern);
    std::vector<Captures> matches;
    MatchAll(pattern, 0, words, 0, Captures(), &matches);
    if (matches.empty()) continue;
    Words verb;
    for (const std::string& tok : pattern) {
      if (tok != "X" && tok != "Y" && tok != "PREP") verb.push_back(tok);
    }
    if (templates[t].pattern == std::string("go X")) {
      static const std::set<std::string> kNotAnObject = {
          "left",   "right",  "forward",  "forwards", "back", "backwards", "home", "up",
          "down",   "away",   "there",    "here",     "next", "to",        "near", "by",
          "behind", "around", "straight", "ahead",    "on",   "in",        "out",  "over"};
      if (words.size() < 2 || Contains(kNotAnObject, words[1]) ||
          Contains(ClauseStarters(), words[1])) {
        continue;
      }
    }
    for (const Captures& cap : matches) {
      Clause c;
      c.action = templates[t].action;
      c.verb = JoinWords(verb);
      c.negated = negated;
      const Words x = Slice(words, cap.x_begin, cap.x_end);
      c.objects = ParseNpList(x);
      bool ok = !c.objects.empty() && !EndsDangling(x) && !HoldsAVerb(x);
      for (const NounPhrase& np : c.objects) ok = ok && NamesSomething(np);
      if (cap.has_y) {
        const Words y = Slice(words, cap.y_begin, cap.y_end);
        c.destination.push_back(ParseNp(y, 0));
        c.destination_words =
            cap.p_end > cap.p_begin ? JoinWords(words, cap.p_begin, cap.p_end) : "to";
        // "to the left of the green barrel": a place by a landmark; the landmark says where.
        NounPhrase& d = c.destination[0];
        if (d.empty_head && !d.pronoun && d.landmark.size() == 1 && d.excluded.empty()) {
          c.destination_words = d.relation_words;
          NounPhrase landmark = d.landmark[0];
          d = landmark;
        }
        ok = ok && !EndsDangling(y) && !HoldsAVerb(y) && NamesSomething(c.destination[0]);
      }
      if (ok) readings.push_back(c);
    }
    if (readings.empty()) {
      // "move X to Y" cut inside "next to": a later template may read it ("move X PREP Y").
      if (error->empty()) {
        *error = "\"" + JoinWords(words) + "\" names no object to " + JoinWords(verb);
      }
      continue;
    }
    error->clear();
    // A template with a preposition ("move X next to Y") may also be read as the same verb
    // without one, the relation then describing the object ("move [the crate next to Y]").
    if (std::find(pattern.begin(), pattern.end(), "PREP") != pattern.end() &&
        templates[t].action == Action::kMove) {
      for (size_t u = t + 1; u < templates.size(); ++u) {
        const Words other = Split(templates[u].pattern);
        if (other.front() != pattern.front() ||
            std::find(other.begin(), other.end(), "Y") != other.end()) {
          continue;
        }
        std::vector<Captures> more;
        MatchAll(other, 0, words, 0, Captures(), &more);
        for (const Captures& cap : more) {
          Clause c;
          c.action = templates[u].action;
          c.verb = JoinWords(verb);
          c.negated = negated;
          c.objects = ParseNpList(Slice(words, cap.x_begin, cap.x_end));
          if (c.objects.size() == 1 && c.objects[0].relation != Relation::kNone &&
              c.objects[0].relation != Relation::kLeftmost &&
              c.objects[0].relation != Relation::kRightmost) {
            readings.push_back(c);
          }
        }
        break;
      }
    }
    return readings;
  }
  return readings;
}

std::string DescribeNp(const NounPhrase& np) {
  std::string s = "[" + (np.pronoun ? "PRONOUN " + np.text : np.empty_head ? "*" : np.text);
  if (np.relation != Relation::kNone) {
    s += std::string(" |") + (np.relation_negated ? " not " : " ") + RelationName(np.relation);
    if (!np.landmark.empty()) s += ": " + DescribeNp(np.landmark[0]);
  }
  for (const NounPhrase& ex : np.excluded) s += " | except: " + DescribeNp(ex);
  return s + "]";
}

}  // namespace

const char* ActionName(Action action) {
  switch (action) {
    case Action::kPickUp:
      return "pick_up";
    case Action::kGoTo:
      return "go_to";
    case Action::kWhereIs:
      return "where_is";
    case Action::kFind:
      return "find";
    case Action::kBring:
      return "bring";
    case Action::kPut:
      return "put";
    case Action::kMove:
      return "move";
    case Action::kStop:
      return "stop";
    case Action::kTopic:
      return "topic";
  }
  return "find";
}

const char* RelationName(Relation relation) {
  switch (relation) {
    case Relation::kNone:
      return "";
    case Relation::kNear:
      return "near";
    case Relation::kLeftOf:
      return "left_of";
    case Relation::kRightOf:
      return "right_of";
    case Relation::kInFrontOf:
      return "in_front_of";
    case Relation::kBehind:
      return "behind";
    case Relation::kOn:
      return "on";
    case Relation::kUnder:
      return "under";
    case Relation::kLeftmost:
      return "leftmost";
    case Relation::kRightmost:
      return "rightmost";
  }
  return "";
}

std::string NounPhrase::Describe() const { return DescribeNp(*this); }

std::string Clause::Describe() const {
  std::string s = negated ? "NOT " : "";
  s += ActionName(action);
  for (const NounPhrase& np : objects) s += " " + np.Describe();
  if (!destination.empty()) s += " -> " + destination_words + " " + destination[0].Describe();
  return s;
}

NounPhrase ParseNounPhrase(std::string_view text) { return ParseNp(Tokenize(text), 0); }

std::vector<std::string> SupportedPhrasings() {
  return {"pick up X / grab X / take X / get X",
          "go to X / drive to X / navigate to X / approach X / take me to X",
          "where is X / where did you see X / have you seen X / locate X",
          "find X / look for X / search for X / show me X",
          "bring X [to Y] / bring me X / fetch X / I need X / take X to Y",
          "move X [to|next to|... Y] / push X",
          "put X on|in|onto|into|next to|... Y / place X on Y / drop X at Y / load X onto Y",
          "stop / halt / cancel / never mind",
          "X, Y may have a relation with its own landmark: next to, near, by, beside, left of,",
          "  right of, in front of, behind, on, under, closest to (\"the crate next to the",
          "  generator\"), or \"on the left\" / \"on the right\"; exclusions (\"the crate, not",
          "  the red one\"); alternatives (\"X or Y\": a question); corrections (\"X, no, Y\")",
          "clauses chain with \"and then\", \"then\", \", and\", \"before\", \"after\"; \"it\" / "
          "\"that",
          "  one\" is the previous clause's object, \"them\" all of its objects",
          "\"don't ...\" / \"not X\" is refused, never acted on, and rules X out of the rest;",
          "  \"bot,\", \"please\", \"could you\", \"thanks\" are ignored",
          "what these do not hold, an English parser (Link Grammar) reads: serial verbs (\"go",
          "  pick up X\", \"hurry and fetch X\"), polite preambles (\"may I ask you to ...\"),",
          "  verbless goals and tours (\"to the forklift\", \"first X, then Y\"), \"X, grab it\";",
          "  names match through WordNet's synonyms and hypernyms too, below a taught name"};
}

// No determiner ("wood pallet, grab it", "go to generator then ladder"): a noun phrase when the
// parser reads it as the object of a verb ("find the wood pallet"): a noun, no verb, no word
// left unlinked.
bool IsNounPhraseBySyntax(const Words& words) {
  static const std::set<std::string> kDeterminers = {"the",   "a",  "an",   "that", "this", "those",
                                                     "these", "my", "your", "our",  "its"};
  Words framed = {"find"};
  if (!words.empty() && !Contains(kDeterminers, words.front())) framed.push_back("the");
  const size_t first = framed.size();
  // A noun compound WordNet knows is one noun to the parser ("the trash can": not "can.v").
  for (size_t i = 0; i < words.size(); ++i) {
    if (i + 1 < words.size() && Lexicon::Get().IsNoun({words[i], words[i + 1]})) {
      framed.push_back("thing");
      ++i;
    } else {
      framed.push_back(words[i]);
    }
  }
  const std::optional<Syntax> syntax = LinkParser::Get().Parse(framed);
  if (!syntax || syntax->null_count > 0) return false;
  bool noun = false;
  for (size_t i = first; i < syntax->words.size(); ++i) {
    const std::string& w = syntax->words[i].word;
    const bool gerund = w.size() > 4 && w.compare(w.size() - 3, 3, "ing") == 0 &&
                        (syntax->words[i].tag.empty() || syntax->words[i].tag[0] == 'g');
    if (syntax->IsVerb(i) || gerund) return false;  // "picking up the red crate"
    noun = noun || syntax->IsNoun(i);
  }
  return noun;
}

// Starts with a determiner: "the blue truck", "a crate", "that one".
bool StartsAsNounPhrase(const Words& words) {
  static const std::set<std::string> kDeterminers = {
      "the", "a",   "an",   "that", "this", "those", "these", "my",     "your",
      "our", "its", "both", "all",  "any",  "some",  "one",   "either", "not"};
  return !words.empty() && Contains(kDeterminers, words.front());
}

// A topic said without a determiner counts only when the next clause points back to it ("wood
// pallet, grab it", "red crate, pick up"); else "roger, picking up the red crate" would make a
// topic of "roger".
bool ReferredBackTo(const std::vector<Words>& clauses, size_t k) {
  if (k + 1 >= clauses.size()) return false;
  const Words& next = clauses[k + 1];
  static const std::set<std::string> kBack = {"it", "them", "there", "that", "one"};
  size_t content = 0;
  for (const std::string& w : next) {
    if (Contains(kBack, w)) return true;
    content += w != "," && w != "." && w != "<before>" && w != "<after>";
  }
  return content <= 3;  // a verb with no object: "pick up", "grab, quick"
}

// A noun phrase, not a sentence the grammar does not know ("before you go to X").
bool LooksLikeNounPhrase(const Words& words) {
  static const std::set<std::string> kNotInNounPhrases = {
      "you",    "i",   "we",   "if",  "before", "after", "when",
      "unless", "has", "have", "can", "will",   "should"};
  // Clause starters that also occur in noun phrases ("the crate that is ...", "any crate").
  static const std::set<std::string> kAlsoInNounPhrases = {"is", "not", "any", "do", "see"};
  for (const std::string& w : words) {
    // A word that starts clauses may still be a noun: "the trash can".
    if (Contains(kNotInNounPhrases, w) ||
        (Contains(ClauseStarters(), w) && !Contains(kAlsoInNounPhrases, w))) {
      return IsNounPhraseBySyntax(words);
    }
  }
  // It starts as noun phrases do: "the blue truck", "a crate", "that one".
  static const std::set<std::string> kDeterminers = {
      "the", "a",   "an",   "that", "this", "those", "these", "my",     "your",
      "our", "its", "both", "all",  "any",  "some",  "one",   "either", "not"};
  if (words.empty()) return false;
  if (Contains(kDeterminers, words.front())) return true;
  return IsNounPhraseBySyntax(words);
}

// ---------------------------------------------------------------------------------------------
// What the parser reads where the templates do not (Link Grammar, syntax.h).

// Words before the content verb that make what follows not a plain command: a negation (then the
// clause is refused by the rules, not here) or a condition ("if you see the graffiti, ...").
bool PrefixForbidsAction(const Words& prefix) {
  static const std::set<std::string> kNegations = {"not",     "never",  "no",     "stop",
                                                   "without", "nobody", "nothing"};
  static const std::set<std::string> kConditions = {"if",    "when",   "unless", "once",
                                                    "until", "before", "after",  "while"};
  for (size_t i = 0; i < prefix.size(); ++i) {
    if (Contains(kNegations, prefix[i])) return true;
    // A condition, unless it is a polite one: "if you could", "if you would", "if you can".
    if (Contains(kConditions, prefix[i])) {
      static const std::set<std::string> kPoliteModals = {"could", "would", "can", "will"};
      const bool polite = prefix[i] == "if" && i + 2 < prefix.size() + 1 && i + 1 < prefix.size() &&
                          prefix[i + 1] == "you" && i + 2 < prefix.size() &&
                          Contains(kPoliteModals, prefix[i + 2]);
      if (!polite) return true;
    }
  }
  return false;
}

// The conditions that only ask politely: the listener's convenience, not a condition on the
// world ("unless I say so", "if the ladder is free" are not in this table).
const std::vector<Words>& PoliteConditions() {
  static const std::vector<Words> kPoliteConditions = {
      {"if", "you", "would", "be", "so", "kind"},
      {"if", "you", "could"},
      {"if", "you", "can"},
      {"if", "you", "please"},
      {"if", "possible"},
      {"if", "you", "do", "not", "mind"},
      {"if", "it", "is", "not", "too", "much", "trouble"},
      {"when", "you", "are", "ready"},
      {"when", "you", "can"},
      {"when", "you", "get", "a", "chance"},
      {"whenever", "you", "can"},
      {"whenever", "you", "are", "ready"}};
  return kPoliteConditions;
}

// "picking", "going": an -ing form, not a verb that ends so ("bring", "string").
bool IsGerund(const std::string& w) {
  return w.size() > 4 && w.compare(w.size() - 3, 3, "ing") == 0 && !Contains(ClauseStarters(), w);
}

// Whether the words before a verb ask for it to be done (see ReadBySyntax).
bool AsksForTheVerb(const Words& prefix, const SyntaxWord& verb) {
  // The parser's tag for a past or third-person form ("picked.v-d", "goes.v-s"); "put.v-d"
  // is also the bare verb, so a past tag counts only for a word that is not a template verb.
  if (verb.tag != "v" && verb.tag != "g" && !Contains(ClauseStarters(), verb.word)) return false;
  static const std::set<std::string> kQuestions = {
      "why", "did", "what", "how", "who", "whether", "have", "has", "had", "want", "wanted"};
  for (const std::string& w : prefix) {
    if (Contains(kQuestions, w)) return false;
  }
  if (prefix.empty()) return true;
  static const std::set<std::string> kBefore = {
      "to",  "and",   "please", "kindly", "just", "possibly", "then", ",",       "go",  "come",
      "run", "hurry", "rush",   "me",     "us",   "by",       "now",  "quickly", "also"};
  static const std::set<std::string> kModals = {"could", "would", "can", "will"};
  const std::string& before = prefix.back();
  if (Contains(kBefore, before)) return true;
  // "could you grab X", "if you could grab X": a modal the listener is asked with.
  if (Contains(kModals, before)) return prefix.size() >= 2 && prefix[prefix.size() - 2] == "you";
  return false;
}

// The action of a clause whose verb is not first: the parser's verbs, in order, each tried as
// the start of the clause proper. "may I ask you to go to the generator" -> "go to the
// generator"; serial verbs: "go pick up the red crate" -> "pick up the red crate", "hurry and
// fetch X", "help me find X", "start by going to X". A verbless clause that goes somewhere: "to
// the forklift", "over to the water tank", "back to the generator" -> "go to ...". A verbless
// question: "where laptop", "laptop, where?" -> "where is ...".
std::vector<Clause> ReadBySyntax(const Words& said, bool negated, std::string* error) {
  std::vector<Clause> readings;
  // "next stop, the ladder": where to go next.
  static const std::vector<Words> kGoalMarkers = {
      {"next", "stop", ","}, {"next", "stop"}, {"next", "stop", "is"}};
  Words words = said;
  // "if it's not too much trouble, bring me X": the polite condition goes.
  for (const Words& polite : PoliteConditions()) {
    if (words.size() > polite.size() + 1 && StartsWith(words, 0, polite) &&
        words[polite.size()] == ",") {
      words.erase(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(polite.size() + 1));
      break;
    }
  }
  for (const Words& marker : kGoalMarkers) {
    if (words.size() > marker.size() && StartsWith(words, 0, marker)) {
      words.erase(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(marker.size()));
      words.insert(words.begin(), {"to"});
      break;
    }
  }
  const std::optional<Syntax> syntax = LinkParser::Get().Parse(words);
  if (!syntax) return readings;
  // A condition anywhere ("only pick up X if it is next to Y") is not a command to act on.
  if (PrefixForbidsAction(words)) return readings;
  for (size_t k = 1; k < words.size() && readings.empty(); ++k) {
    if (!syntax->IsVerb(k) && words[k] != "where") continue;
    // "(go check) where the water tank is" asks "where is the water tank".
    if (words[k] == "where" && words.back() == "is" && words.size() > k + 2) {
      if (PrefixForbidsAction(Slice(words, 0, k))) break;
      Words where = {"where", "is"};
      for (size_t j = k + 1; j + 1 < words.size(); ++j) where.push_back(words[j]);
      std::string e;
      readings = ReadClause(where, negated, &e);
      continue;
    }
    // A noun before the verb is its subject or an instrument ("the red crate has to go to X",
    // "use the forklift to pick up X"): not a command to do that verb.
    if (syntax->IsNoun(k - 1) || (k >= 2 && syntax->IsNoun(k - 2))) break;
    bool subject = false;
    for (size_t j = 0; j < k; ++j) subject = subject || syntax->IsNoun(j);
    if (subject) break;
    // "roger, picking up the red crate" reports; "start by going to X" asks.
    if (IsGerund(words[k]) && words[k - 1] != "by") continue;
    // A question or a statement is not a command: "why did you pick up X", "did you go to X",
    // "I picked up X", "he will go to X". The verb must be asked for: after "to", "and", a
    // motion ("go pick up"), "help me", a request's modal ("could you", "if you would"), or a
    // softener ("please", "kindly").
    if (!AsksForTheVerb(Slice(words, 0, k), syntax->words[k])) continue;
    Words rest = Slice(words, k, words.size());
    NormalizeVerb(&rest);
    std::string e;
    readings = ReadClause(rest, negated, &e);
  }
  if (!readings.empty()) return readings;
  static const std::set<std::string> kTo = {"to", "towards", "toward"};
  // Before the "to": only words that say how ("back to", "straight to", "over to").
  static const std::set<std::string> kManner = {"back", "over",  "off",    "straight", "up",
                                                "down", "right", "across", "along",    "on",
                                                "out",  "then",  "and",    "now",      "first"};
  for (size_t k = 0; k < words.size() && k < 3; ++k) {
    if (!Contains(kTo, words[k])) {
      if (!Contains(kManner, words[k])) break;
      continue;
    }
    Words go = {"go", "to"};
    go.insert(go.end(), words.begin() + static_cast<std::ptrdiff_t>(k + 1), words.end());
    return ReadClause(go, negated, error);
  }
  // A question about where something is ("laptop, where?", "where laptop"): only a query,
  // never a motion, so the other words are kept as the noun phrase and grounded as they are.
  if (std::find(words.begin(), words.end(), "where") != words.end()) {
    Words where = {"where", "is"};
    for (const std::string& w : words) {
      if (w != "where" && w != "," && w != ".") where.push_back(w);
    }
    if (where.size() > 2) return ReadClause(where, negated, error);
  }
  return readings;
}

// A clause that only sets the tone ("hurry up", "excuse me", "sorry to bother you", "come",
// "thank you so much"): the parser finds no noun in it that could name an object, and it holds
// no negation. Dropped when another clause says what to do.
bool IsDiscourseOnly(const Words& words) {
  Words bare;
  for (const std::string& w : words) {
    if (w != "," && w != "." && w != "please") bare.push_back(w);
  }
  if (std::find(PoliteConditions().begin(), PoliteConditions().end(), bare) !=
      PoliteConditions().end()) {
    return true;
  }
  // Neither a negation nor another condition ("unless I say so") is only tone.
  static const std::set<std::string> kNegations = {
      "not",   "never", "no",   "do",    "stop",   "don",      "if",    "unless",
      "until", "when",  "once", "after", "before", "whenever", "while", "wait"};
  for (const std::string& w : words) {
    if (Contains(kNegations, w)) return false;
  }
  // A motion before the verb that acts: "run and get X", "come and take X", "hurry, fetch X".
  static const std::set<std::string> kMotions = {"run",  "hurry", "come", "rush",
                                                 "dash", "go",    "try"};
  static const std::set<std::string> kParticles = {"over",  "on",      "up",  "ahead", "along",
                                                   "quick", "quickly", "now", "back"};
  if (!words.empty() && words.size() <= 2 && Contains(kMotions, words[0]) &&
      (words.size() == 1 || Contains(kParticles, words[1]))) {
    return true;  // "run over and get X", "try and find X", "come on, ..."
  }
  // Greetings and thanks: "thanks a lot, and now ...", "hello robot, ...".
  static const std::set<std::string> kSocial = {
      "thanks", "thank", "you", "a",     "lot",   "so",    "much", "very",  "cheers", "ok",
      "okay",   "hey",   "hi",  "hello", "there", "robot", "bot",  "great", "good",   "job"};
  if (std::all_of(words.begin(), words.end(), [](const std::string& w) {
        return Contains(kSocial, w) || w == "," || w == ".";
      })) {
    return true;
  }
  if (IsNounPhraseBySyntax(words)) return false;  // "box. pick it up."
  const std::optional<Syntax> syntax = LinkParser::Get().Parse(words);
  if (!syntax) return false;
  static const std::set<std::string> kNotObjects = {"you",   "me",  "it",     "chance", "bother",
                                                    "hurry", "sec", "second", "moment"};
  static const std::set<std::string> kDeterminers = {"the", "a",    "an",  "this",  "that",
                                                     "my",  "your", "our", "those", "these"};
  for (size_t k = 0; k < words.size(); ++k) {
    if (Contains(kNotObjects, words[k])) continue;
    // A noun, or what a determiner introduces ("if you see the graffiti": the parser's
    // dictionary calls "graffiti" an adjective).
    if (syntax->IsNoun(k) || (k > 0 && Contains(kDeterminers, words[k - 1]))) return false;
  }
  return true;
}

StatusOr<ParsedCommand> ParseCommand(std::string_view text) {
  if (text.size() > kMaxCommandChars) {
    return InvalidArgument("command too long: " + std::to_string(text.size()) +
                           " characters (at most " + std::to_string(kMaxCommandChars) + ")");
  }
  const Words all = Tokenize(text);
  if (all.size() > kMaxCommandWords) {
    return InvalidArgument("command too long: " + std::to_string(all.size()) + " words (at most " +
                           std::to_string(kMaxCommandWords) + ")");
  }
  std::vector<Words> clauses = SplitClauses(all);
  if (clauses.empty()) return InvalidArgument("empty command");
  // A tour said without verbs: "first the generator, then the washing machine", "generator,
  // then forklift, then water tank": two or more clauses, each only a noun phrase (once its
  // sequence words are gone), are places to go to, in order.
  // Only with a word that says "in order" ("then", "first", "next"), and no negation.
  const auto said_anywhere = [&all](const std::set<std::string>& any) {
    return std::any_of(all.begin(), all.end(),
                       [&any](const std::string& w) { return any.count(w) > 0; });
  };
  if (clauses.size() >= 2 && said_anywhere({"then", "first", "next", "after", "finally"}) &&
      !said_anywhere({"not", "no", "never", "stop", "do", "don", "without", "except"})) {
    static const std::set<std::string> kSequenceWords = {"first",   "next",  "then", "last",
                                                         "finally", "after", "that", ","};
    std::vector<Words> tour;
    for (const Words& c : clauses) {
      Words np;
      for (const std::string& w : c) {
        if (!Contains(kSequenceWords, w) && w != "and" && w != "<after>" && w != "<before>") {
          np.push_back(w);
        }
      }
      if (np.empty()) continue;
      std::string e;
      // A noun phrase and nothing else: "the ladder is broken" is not a place to go.
      static const std::set<std::string> kFinite = {"is",  "are", "was",  "were", "has",  "have",
                                                    "had", "be",  "been", "will", "must", "should"};
      const bool finite = std::any_of(np.begin(), np.end(),
                                      [](const std::string& w) { return Contains(kFinite, w); });
      if (!ReadClause(np, false, &e).empty() || !LooksLikeNounPhrase(np) || finite) {
        tour.clear();
        break;
      }
      Words go = {"go", "to"};
      go.insert(go.end(), np.begin(), np.end());
      tour.push_back(go);
    }
    if (tour.size() >= 2) clauses = tour;
  }
  ParsedCommand command;
  std::string first_error;
  std::vector<std::string> order;  // per parsed clause: "<before>", "<after>" or ""
  // "pick up the red crate. no. the engine crate.": what follows replaces the clause before.
  bool correcting = false;
  const std::vector<Words>& kCorrectionClauses = Corrections().clauses;
  bool dangling_negation = false;
  for (size_t k = 0; k < clauses.size(); ++k) {
    Words words = clauses[k];
    std::string marker;
    if (!words.empty() && (words.front() == "<before>" || words.front() == "<after>")) {
      marker = words.front();
      words.erase(words.begin());
    }
    if (std::find(kCorrectionClauses.begin(), kCorrectionClauses.end(), words) !=
        kCorrectionClauses.end()) {
      // ... as does a correction with nothing after it: "go to the ladder. no."
      if (k + 1 == clauses.size()) dangling_negation = true;
      correcting = !command.clauses.empty();
      continue;
    }
    // "No, pick up the engine crate": the correction opens the clause.
    for (const Words& opener : Corrections().openers) {
      if (words.size() > opener.size() && StartsWith(words, 0, opener)) {
        words.erase(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(opener.size()));
        correcting = !command.clauses.empty();
        break;
      }
    }
    // "don't forget to pick up X" asks for X: a negation that is not one.
    static const std::vector<Words> kNotNegations = {{"do", "not", "forget", "to"},
                                                     {"please", "do", "not", "forget", "to"},
                                                     {"remember", "to"},
                                                     {"please", "remember", "to"},
                                                     {"be", "sure", "to"},
                                                     {"make", "sure", "to"}};
    for (const Words& p : kNotNegations) {
      if (words.size() > p.size() && StartsWith(words, 0, p)) {
        words.erase(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(p.size()));
        break;
      }
    }
    // "no need to go to the forklift", "you don't have to ...": nothing to do.
    bool negated = false;
    static const std::vector<Words> kNoNeed = {{"there", "is", "no", "need", "to"},
                                               {"no", "need", "to"},
                                               {"no", "need", "for"},
                                               {"you", "do", "not", "have", "to"},
                                               {"you", "do", "not", "need", "to"},
                                               {"no", "need", "to", "bother", "to"}};
    for (const Words& p : kNoNeed) {
      if (words.size() > p.size() && StartsWith(words, 0, p)) {
        words.erase(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(p.size()));
        negated = true;
        break;
      }
    }
    const Words said = words;  // before politeness goes ("to the forklift" loses its "to")
    StripPoliteness(&words);
    if (!IsStop(words)) {
      while (!words.empty()) {
        if (StartsWith(words, 0, {"do", "not"})) {
          words.erase(words.begin(), words.begin() + 2);
        } else if (words.front() == "not" || words.front() == "never") {
          words.erase(words.begin());
        } else {
          break;
        }
        negated = true;
        StripPoliteness(&words);
      }
    }
    // What a hurried speaker adds at the end: "fetch the extinguisher quick", "... asap".
    static const std::set<std::string> kHurry = {"quick",       "quickly", "fast",  "asap",
                                                 "immediately", "now",     "pronto"};
    if (!IsStop(words)) {
      while (words.size() > 1 && Contains(kHurry, words.back())) words.pop_back();
    }
    NormalizeVerb(&words);
    // "leave the red crate alone", "stay away from X", "avoid X": negations of acting on X.
    if (words.size() > 2 && words.front() == "leave" && words.back() == "alone") {
      words = Slice(words, 0, words.size() - 1);
      negated = true;
    } else if (StartsWith(words, 0, {"stay", "away", "from"}) ||
               StartsWith(words, 0, {"keep", "away", "from"})) {
      words = Slice(words, 2, words.size());
      negated = true;
    } else if (words.size() > 1 && words.front() == "avoid") {
      negated = true;
    }
    // "go to the ladder, don't": a negation with nothing after it takes back what came before.
    if (words.empty() && negated) dangling_negation = true;
    if (words.empty() || IsOnlyPoliteness(words)) continue;
    static const std::vector<Words> kInterjections = {
        {"no", "wait"},          {"oh", "wait"},  {"wait", "no"}, {"hang", "on"},
        {"wait", "a", "second"}, {"i", "repeat"}, {"i", "said"},  {"whatever", "you", "do"},
        {"please", "listen"},    {"listen"},      {"look"}};
    if (std::find(kInterjections.begin(), kInterjections.end(), clauses[k]) !=
        kInterjections.end()) {
      continue;
    }
    while (words.size() > 1 && (words.back() == "," || words.back() == ".")) words.pop_back();
    std::string error;
    ParsedClause parsed;
    parsed.text = JoinWords(words);
    parsed.readings = ReadClause(words, negated, &error);
    // "pick up" read as "pick [up]": a particle is no object ("red crate, pick up").
    static const std::set<std::string> kParticles = {"up", "down", "out", "off", "over"};
    const bool particle_object =
        !parsed.readings.empty() &&
        std::all_of(parsed.readings.begin(), parsed.readings.end(), [](const Clause& c) {
          return c.objects.size() == 1 && Contains(kParticles, c.objects[0].text);
        });
    if (particle_object) parsed.readings.clear();
    if (parsed.readings.empty()) {
      // The parser's reading where no template matched.
      std::string syntax_error;
      parsed.readings = ReadBySyntax(words, negated, &syntax_error);
      if (parsed.readings.empty() && said != words && !negated) {
        parsed.readings = ReadBySyntax(said, negated, &syntax_error);
      }
      // A verb without its object after a topic: "wood pallet, grab", "the ladder, go there".
      const bool after_topic = !command.clauses.empty() &&
                               command.clauses.back().readings.front().action == Action::kTopic;
      if (parsed.readings.empty() && after_topic && words.size() <= 3) {
        Words with_it = words;
        if (with_it.back() == "there") with_it.pop_back();
        if (with_it.size() == 1 && with_it[0] == "go") {
          with_it.insert(with_it.end(), {"to", "it"});
        } else if (with_it.size() == 1 && with_it[0] == "where") {
          with_it.insert(with_it.end(), {"is", "it"});  // "laptop, where?"
        } else {
          with_it.push_back("it");
        }
        NormalizeVerb(&with_it);
        std::string e;
        parsed.readings = ReadClause(with_it, negated, &e);
      }
      if (!parsed.readings.empty()) error.clear();
      // A preamble that only sets the tone, before the clause that acts.
      // ("roger, picking up the red crate" is a report, not a preamble and a command.)
      const bool report =
          k + 1 < clauses.size() && !clauses[k + 1].empty() && IsGerund(clauses[k + 1][0]);
      if (parsed.readings.empty() && !negated && command.clauses.empty() &&
          k + 1 < clauses.size() && !report && IsDiscourseOnly(words)) {
        continue;
      }
    }
    if (parsed.readings.empty()) {
      // A noun phrase on its own: what a later "it" refers to ("the crate by the generator,
      // pick it up"), or what a negation refuses ("not the generator").
      NounPhrase np = ParseNp(words, 0);
      const bool later = k + 1 < clauses.size();
      // A bare noun phrase after a clause repeats its verb: "pick up the red crate, then the
      // engine crate".
      if (error.empty() && !negated && !command.clauses.empty() && NamesSomething(np) &&
          command.clauses.back().readings.front().action != Action::kTopic &&
          command.clauses.back().readings.front().action != Action::kStop &&
          !command.clauses.back().readings.front().negated && LooksLikeNounPhrase(words)) {
        Clause again = command.clauses.back().readings.front();
        again.objects = ParseNpList(words);
        parsed.readings.push_back(again);
        if (correcting) {
          command.clauses.pop_back();
          order.pop_back();
          correcting = false;
        }
        command.clauses.push_back(parsed);
        order.push_back(marker);
        continue;
      }
      // "don't touch the bottle": an unknown verb, negated; what it names is still ruled out.
      if (negated && error.empty() && words.size() > 1 && !Contains(EmptyHeadWords(), words[0])) {
        np = ParseNp(Slice(words, 1, words.size()), 0);
      }
      if (error.empty() && NamesSomething(np) && !np.pronoun && (later || negated) &&
          words.size() <= 12 && (negated || LooksLikeNounPhrase(words)) &&
          (negated || StartsAsNounPhrase(words) || ReferredBackTo(clauses, k))) {
        Clause topic;
        topic.action = Action::kTopic;
        topic.negated = negated;
        topic.objects.push_back(np);
        parsed.readings.push_back(topic);
      } else {
        if (first_error.empty()) {
          first_error =
              !error.empty() ? error : "no action recognised in \"" + JoinWords(words) + "\"";
        }
        continue;
      }
    }
    if (correcting && !command.clauses.empty()) {
      command.clauses.pop_back();
      order.pop_back();
    }
    correcting = false;
    command.clauses.push_back(parsed);
    order.push_back(marker);
  }
  if (dangling_negation) {
    for (ParsedClause& c : command.clauses) {
      for (Clause& r : c.readings) r.negated = true;
    }
  }
  // "before you go to X, pick up Y" is Y then X; "X after you Y" is Y then X.
  for (size_t k = 0; k < command.clauses.size(); ++k) {
    if (order[k] == "<before>" && k == 0 && command.clauses.size() > 1) {
      std::swap(command.clauses[0], command.clauses[1]);
      std::swap(order[0], order[1]);
    } else if (order[k] == "<after>" && k > 0) {
      std::swap(command.clauses[k - 1], command.clauses[k]);
    }
  }
  if (!first_error.empty() || command.clauses.empty()) {
    std::string help =
        first_error.empty() ? "nothing to do in \"" + std::string(text) + "\"" : first_error;
    if (first_error.rfind("no action", 0) == 0) {
      help += "; understood: ";
      const auto phrasings = SupportedPhrasings();
      for (size_t i = 0; i < 6 && i < phrasings.size(); ++i) help += (i ? "; " : "") + phrasings[i];
    }
    return InvalidArgument(help);
  }
  return command;
}

}  // namespace reacq::planner
