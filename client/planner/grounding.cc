#include "client/planner/grounding.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <set>
#include <sstream>

#include "client/planner/lexicon.h"
#include "core/common/text.h"

namespace reacq::planner {
namespace {

// Words that carry no identity ("the pallet of tires" = "tire pallet").
const std::set<std::string>& FillerWords() {
  static const std::set<std::string> words = {
      "a",     "an",    "the",    "of",   "some",   "that",    "this",      "these",    "those",
      "my",    "your",  "our",    "its",  "their",  "please",  "one",       "thing",    "object",
      "for",   "to",    "there",  "here", "over",   "again",   "now",       "me",       "and",
      "just",  "any",   "kind",   "sort", "item",   "called",  "named",     "which",    "is",
      "are",   "was",   "were",   "you",  "u",      "we",      "us",        "him",      "her",
      "them",  "all",   "yonder", "last", "seen",   "located", "sitting",   "standing", "lying",
      "stuff", "other", "both",   "all",  "either", "number",  "whichever", "whatever"};
  return words;
}

// Irregular plurals; everything else goes through the suffix rules of Singular().
const std::map<std::string, std::string>& IrregularPlurals() {
  static const std::map<std::string, std::string> words = {
      {"shelves", "shelf"}, {"knives", "knife"},  {"people", "person"},   {"children", "child"},
      {"men", "man"},       {"women", "woman"},   {"feet", "foot"},       {"mice", "mouse"},
      {"teeth", "tooth"},   {"leaves", "leaf"},   {"halves", "half"},     {"wolves", "wolf"},
      {"boxes", "box"},     {"series", "series"}, {"species", "species"}, {"glasses", "glass"}};
  return words;
}

// A small synonym table, word sequence -> canonical words. Applied to names and expressions
// alike, so either spelling in a name matches either in a command.
const std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>>& Synonyms() {
  static const std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>> table = {
      {{"tyre"}, {"tire"}},
      {{"lorry"}, {"truck"}},
      {{"carton"}, {"box"}},
      {{"cardboard", "box"}, {"box"}},
      {{"skid"}, {"pallet"}},
      {{"washer"}, {"washing", "machine"}},
      {{"washing", "mashine"}, {"washing", "machine"}},
      {{"wash", "machine"}, {"washing", "machine"}},
      {{"genny"}, {"generator"}},
      {{"bin"}, {"trash", "can"}},
      {{"reddish"}, {"red"}},
      {{"bluish"}, {"blue"}},
      {{"blueish"}, {"blue"}},
      {{"greenish"}, {"green"}},
      {{"yellowish"}, {"yellow"}},
      {{"greyish"}, {"gray"}},
      {{"grayish"}, {"gray"}},
      {{"whitish"}, {"white"}},
      {{"blackish"}, {"black"}},
      {{"brownish"}, {"brown"}},
      {{"forklift", "truck"}, {"forklift"}},
      {{"fork", "lift", "truck"}, {"forklift"}},
      {{"laundry", "machine"}, {"washing", "machine"}},
      {{"fridge"}, {"refrigerator"}},
      {{"genset"}, {"generator"}},
      {{"gen", "set"}, {"generator"}},
      {{"couch"}, {"sofa"}},
      {{"settee"}, {"sofa"}},
      {{"bicycle"}, {"bike"}},
      {{"mug"}, {"cup"}},
      {{"automobile"}, {"car"}},
      {{"tv"}, {"television"}},
      {{"telly"}, {"television"}},
      {{"trashcan"}, {"trash", "can"}},
      {{"garbage", "can"}, {"trash", "can"}},
      {{"garbage", "bin"}, {"trash", "can"}},
      {{"rubbish", "bin"}, {"trash", "can"}},
      {{"waste", "bin"}, {"trash", "can"}},
      {{"dustbin"}, {"trash", "can"}},
      {{"trash", "bin"}, {"trash", "can"}},
      {{"grey"}, {"gray"}},
      {{"large"}, {"big"}},
      {{"huge"}, {"big"}},
      {{"little"}, {"small"}},
      {{"tiny"}, {"small"}},
      {{"wooden"}, {"wood"}},
      {{"drum"}, {"barrel"}},
      {{"poster"}, {"picture"}},
      {{"painting"}, {"picture"}},
      {{"image"}, {"picture"}},
      {{"photo"}, {"picture"}},
      {{"photograph"}, {"picture"}},
      {{"mural"}, {"picture"}},
      {{"two"}, {"2"}},
      {{"three"}, {"3"}},
      {{"four"}, {"4"}},
      {{"five"}, {"5"}},
      {{"six"}, {"6"}},
      {{"seven"}, {"7"}},
      {{"eight"}, {"8"}},
      {{"nine"}, {"9"}},
      {{"ten"}, {"10"}},
      {{"number", "one"}, {"1"}},
      {{"no", "1"}, {"1"}},
  };
  return table;
}

// Attribute classes: an expression word and a name word of the same class that differ
// ("blue truck" vs "red truck") contradict each other.
int AttributeClass(const std::string& word) {
  static const std::map<std::string, int> classes = {
      {"red", 1},    {"blue", 1},    {"green", 1}, {"yellow", 1}, {"black", 1}, {"white", 1},
      {"orange", 1}, {"gray", 1},    {"brown", 1}, {"purple", 1}, {"pink", 1},  {"silver", 1},
      {"big", 2},    {"small", 2},   {"left", 3},  {"right", 3},  {"top", 4},   {"bottom", 4},
      {"upper", 4},  {"lower", 4},   {"front", 5}, {"back", 5},   {"rear", 5},  {"wood", 6},
      {"metal", 6},  {"plastic", 6}, {"steel", 6}, {"empty", 7},  {"full", 7},  {"new", 8},
      {"old", 8}};
  auto it = classes.find(word);
  return it == classes.end() ? 0 : it->second;
}

bool HasDigitChar(const std::string& w) {
  return std::any_of(w.begin(), w.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
}

std::string Singular(const std::string& w) {
  auto irregular = IrregularPlurals().find(w);
  if (irregular != IrregularPlurals().end()) return irregular->second;
  auto ends_with = [&w](const char* suffix) {
    const std::string s(suffix);
    return w.size() > s.size() && w.compare(w.size() - s.size(), s.size(), s) == 0;
  };
  if (w.size() <= 3 || std::any_of(w.begin(), w.end(), [](char c) {
        return std::isdigit(static_cast<unsigned char>(c));
      })) {
    return w;
  }
  if (ends_with("ies") && w.size() > 4) return w.substr(0, w.size() - 3) + "y";
  if (ends_with("sses") || ends_with("xes") || ends_with("ches") || ends_with("shes") ||
      ends_with("zzes")) {
    return w.substr(0, w.size() - 2);
  }
  if (ends_with("ss") || ends_with("us") || ends_with("is")) return w;
  if (ends_with("s")) return w.substr(0, w.size() - 1);
  return w;
}

// The singular of a noun: the suffix rules, else WordNet's morphology for the plurals they do
// not know ("geese", "cacti", "criteria"): only when the rules' word is no noun WordNet knows and
// WordNet's base form is.
std::string BaseNoun(const std::string& w) {
  const std::string singular = Singular(w);
  if (singular != w || w.size() <= 3 || HasDigitChar(w)) return singular;
  const Lexicon& lexicon = Lexicon::Get();
  if (!lexicon.Available() || lexicon.IsNoun({w})) return singular;
  const std::string base = lexicon.BaseForm(w);
  return base != w && lexicon.IsNoun({base}) ? base : singular;
}

std::vector<std::string> Tokenize(std::string_view text) {
  std::vector<std::string> words;
  std::string current;
  auto flush = [&] {
    if (!current.empty()) words.push_back(current);
    current.clear();
  };
  for (size_t i = 0; i < text.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (std::isalnum(c)) {
      current.push_back(static_cast<char>(std::tolower(c)));
    } else if (c == '\'' && !current.empty()) {
      // "robot's" -> "robot"; "where's" is handled by the parser before it gets here.
      while (i + 1 < text.size() && std::isalpha(static_cast<unsigned char>(text[i + 1]))) ++i;
      flush();
    } else if (c >= 0x80) {
      current.push_back(static_cast<char>(c));  // keep UTF-8 bytes: names may not be English
    } else {
      flush();
    }
  }
  flush();
  return words;
}

std::vector<std::string> ApplySynonyms(const std::vector<std::string>& words) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < words.size()) {
    size_t best_len = 0;
    const std::vector<std::string>* replacement = nullptr;
    for (const auto& [from, to] : Synonyms()) {
      if (from.size() <= best_len || i + from.size() > words.size()) continue;
      if (std::equal(from.begin(), from.end(), words.begin() + static_cast<std::ptrdiff_t>(i))) {
        best_len = from.size();
        replacement = &to;
      }
    }
    if (replacement != nullptr) {
      out.insert(out.end(), replacement->begin(), replacement->end());
      i += best_len;
    } else {
      out.push_back(words[i]);
      ++i;
    }
  }
  return out;
}

bool HasDigit(const std::string& w) {
  return std::any_of(w.begin(), w.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); });
}

// Edits tolerated between two words, by the length of the shorter: none for 1-3 letters (too
// many short words are one edit apart), one for 4-5, two from 6. Numbers must match exactly
// ("box 1" is not "box 2").
int AllowedEdits(const std::string& a, const std::string& b) {
  if (HasDigit(a) || HasDigit(b)) return 0;
  const size_t n = std::min(a.size(), b.size());
  // A three-letter word that is a four-letter one less a letter ("wod", "blu"): one edit.
  if (n == 3 && std::max(a.size(), b.size()) == 4) {
    const std::string& shorter = a.size() < b.size() ? a : b;
    const std::string& longer = a.size() < b.size() ? b : a;
    for (size_t i = 0; i < longer.size(); ++i) {
      if (longer.substr(0, i) + longer.substr(i + 1) == shorter) return 1;
    }
  }
  if (n <= 3) return 0;
  if (n <= 5) return 1;
  return 2;
}

// Similarity of two words: 1 when equal, 0.85 / 0.7 for one / two tolerated edits, else 0.
double WordSimilarity(const std::string& a, const std::string& b) {
  if (a == b) return 1.0;
  const int allowed = AllowedEdits(a, b);
  if (allowed == 0) return 0.0;
  const int d = EditDistance(a, b, /*transpositions=*/true);
  return d <= allowed ? 1.0 - 0.15 * d : 0.0;
}

std::string Join(const std::vector<std::string>& words) {
  std::string s;
  for (const auto& w : words) s += w;
  return s;
}

struct WordScore {
  double score = 0.0;
  // Every expression word is in the name (within typo tolerance), with no contradiction.
  bool covers = false;
  // ... each one exactly, not through a typo.
  bool covers_exactly = false;
  double matched = 0.0;  // sum of the expression words' similarities
};

WordScore ScoreWords(const std::vector<std::string>& given, const std::vector<std::string>& name) {
  if (given.empty() || name.empty()) return {};
  // Two words said for one of the name ("the tool box on the right" for "red toolbox").
  std::vector<std::string> query;
  for (size_t i = 0; i < given.size(); ++i) {
    if (i + 1 < given.size() &&
        std::find(name.begin(), name.end(), given[i] + given[i + 1]) != name.end() &&
        std::find(name.begin(), name.end(), given[i]) == name.end() &&
        std::find(name.begin(), name.end(), given[i + 1]) == name.end()) {
      query.push_back(given[i] + given[i + 1]);
      ++i;
    } else {
      query.push_back(given[i]);
    }
  }
  // Greedy one-to-one assignment, most similar pairs first.
  struct Pair {
    double sim;
    size_t q, n;
  };
  std::vector<Pair> pairs;
  for (size_t q = 0; q < query.size(); ++q) {
    for (size_t n = 0; n < name.size(); ++n) {
      const double sim = WordSimilarity(query[q], name[n]);
      if (sim > 0.0) pairs.push_back({sim, q, n});
    }
  }
  std::stable_sort(pairs.begin(), pairs.end(),
                   [](const Pair& a, const Pair& b) { return a.sim > b.sim; });
  std::vector<double> query_sim(query.size(), 0.0);
  std::vector<bool> name_used(name.size(), false);
  for (const Pair& p : pairs) {
    if (query_sim[p.q] > 0.0 || name_used[p.n]) continue;
    query_sim[p.q] = p.sim;
    name_used[p.n] = true;
  }
  double matched = 0.0, unmatched = 0.0;
  for (double s : query_sim) {
    matched += s;
    unmatched += 1.0 - s;
  }
  // The same letters split differently ("fork lift" = "forklift", "trashcan").
  double joined = 0.0;
  if (query.size() != name.size()) joined = WordSimilarity(Join(query), Join(name));
  if (matched == 0.0) return {joined, joined > 0.0, joined >= 1.0, joined};
  // An expression word the name lacks costs half as much as a name word the expression lacks:
  // people add words ("the big yellow generator") more often than they drop them.
  const double precision = matched / (matched + 0.5 * unmatched);
  const double recall = matched / static_cast<double>(name.size());
  double score = 2.0 * precision * recall / (precision + recall);
  bool covers = std::all_of(query_sim.begin(), query_sim.end(), [](double s) { return s > 0.0; });
  // Contradicting attributes: an unmatched expression word and an unmatched name word of the
  // same class ("blue truck" for "red truck").
  for (size_t q = 0; q < query.size(); ++q) {
    // A number the name lacks: "box 3" is not "box".
    if (query_sim[q] == 0.0 && HasDigit(query[q])) {
      score *= 0.5;
      covers = false;
      continue;
    }
    const int cls = AttributeClass(query[q]);
    if (query_sim[q] > 0.0 || cls == 0) continue;
    for (size_t n = 0; n < name.size(); ++n) {
      if (!name_used[n] && AttributeClass(name[n]) == cls) {
        score *= 0.5;
        covers = false;
        break;
      }
    }
  }
  if (joined > score) return {joined, true, joined >= 1.0, joined * query.size()};
  const bool exactly =
      covers && std::all_of(query_sim.begin(), query_sim.end(), [](double s) { return s >= 1.0; });
  return {std::min(1.0, score), covers, exactly, matched};
}

// The normalised form of a WordNet lemma, as NormalizeWords gives a name ("trash_can").
std::vector<std::string> NormalizeLemma(const std::vector<std::string>& lemma) {
  std::vector<std::string> words;
  for (const std::string& w : lemma) words.push_back(Singular(w));
  return ApplySynonyms(words);
}

// `words` with words[begin, end) replaced by `with`.
std::vector<std::string> Replaced(const std::vector<std::string>& words, size_t begin, size_t end,
                                  const std::vector<std::string>& with) {
  std::vector<std::string> out(words.begin(), words.begin() + static_cast<std::ptrdiff_t>(begin));
  out.insert(out.end(), with.begin(), with.end());
  out.insert(out.end(), words.begin() + static_cast<std::ptrdiff_t>(end), words.end());
  return out;
}

// A phrase the lexicon may replace: no number ("box 3" is not "box three" nor a "trio"), no
// attribute ("red" is not "loss"): those must match as said.
bool Replaceable(const std::vector<std::string>& phrase) {
  return std::none_of(phrase.begin(), phrase.end(),
                      [](const std::string& w) { return HasDigit(w) || AttributeClass(w) != 0; });
}

// Lexical evidence from WordNet: the best score of `query` against `name` once a phrase of the
// query is replaced by a synonym ("the cask" -> "barrel"), or a phrase of the name by what it is
// a kind of ("laptop" -> "computer": "the computer" may be the laptop). Weighted below an exact
// match (kSynonymWeight < 1; hypernyms less, and less the further up), so that a taught name
// said as taught always wins over one reached through the lexicon. Only phrases of up to three
// words that the other side lacks are replaced.
WordScore LexicalScore(const std::vector<std::string>& query, const std::vector<std::string>& name,
                       bool* synonym) {
  constexpr double kSynonymWeight = 0.85;
  constexpr double kHypernymWeight = 0.8, kHypernymWeightPerLevel = 0.04;
  constexpr size_t kMaxPhrase = 3;
  WordScore best;
  const Lexicon& lexicon = Lexicon::Get();
  if (!lexicon.Available() || query.empty() || name.empty()) return best;
  if (std::any_of(query.begin(), query.end(), HasDigit)) return best;
  *synonym = false;
  auto consider = [&best, synonym](WordScore w, double weight, bool is_synonym) {
    w.score *= weight;
    w.matched *= weight;
    if (w.score > best.score) {
      best = w;
      *synonym = is_synonym;
    }
  };
  const std::set<std::string> name_set(name.begin(), name.end());
  const std::set<std::string> query_set(query.begin(), query.end());
  for (size_t n = 1; n <= kMaxPhrase; ++n) {
    for (size_t i = 0; i + n <= query.size(); ++i) {
      const std::vector<std::string> phrase(query.begin() + static_cast<std::ptrdiff_t>(i),
                                            query.begin() + static_cast<std::ptrdiff_t>(i + n));
      if (std::all_of(phrase.begin(), phrase.end(),
                      [&](const std::string& w) { return name_set.count(w) > 0; }) ||
          !Replaceable(phrase)) {
        continue;
      }
      for (const LexicalAlternative& alt : lexicon.Synonyms(phrase)) {
        if (alt.sense_rank < 1 || alt.sense_rank > lexicon.options().max_synonym_rank) continue;
        consider(ScoreWords(Replaced(query, i, i + n, NormalizeLemma(alt.words)), name),
                 kSynonymWeight, true);
      }
    }
    // What the name is a kind of is what its head is a kind of: only the phrases that end the
    // name ("extinguisher", "fire extinguisher"; not "fire").
    if (n <= name.size()) {
      const size_t i = name.size() - n;
      const std::vector<std::string> phrase(name.begin() + static_cast<std::ptrdiff_t>(i),
                                            name.end());
      const bool said = std::all_of(phrase.begin(), phrase.end(),
                                    [&](const std::string& w) { return query_set.count(w) > 0; });
      if (!said && Replaceable(phrase)) {
        for (const LexicalAlternative& alt : lexicon.Hypernyms(phrase)) {
          consider(ScoreWords(query, Replaced(name, i, i + n, NormalizeLemma(alt.words))),
                   kHypernymWeight - kHypernymWeightPerLevel * alt.depth, false);
        }
      }
    }
  }
  return best;
}

// The other objects whose names hold a word of `words` that `chosen`'s name lacks (not an
// attribute: "the blue truck" for "truck" does not name the blue barrel).
std::vector<Candidate> NamedByTheRest(const std::vector<std::string>& words,
                                      const Candidate& chosen,
                                      const std::vector<NamedObject>& objects) {
  const std::vector<std::string> name = NormalizeWords(chosen.name);
  const std::string joined = Join(name);
  std::vector<Candidate> out;
  for (const std::string& w : words) {
    if (w.size() < 3 || AttributeClass(w) != 0 || HasDigit(w)) continue;
    bool matched = joined.find(w) != std::string::npos;
    for (const std::string& n : name) matched = matched || WordSimilarity(w, n) > 0.0;
    if (matched) continue;
    for (const NamedObject& o : objects) {
      if (o.id == chosen.id) continue;
      const bool already =
          std::any_of(out.begin(), out.end(), [&](const Candidate& c) { return c.id == o.id; });
      if (already) continue;
      for (const std::string& n : NormalizeWords(o.name)) {
        if (WordSimilarity(w, n) >= 0.85) {
          out.push_back({o.id, o.name, GroundingScore(w, o.name)});
          break;
        }
      }
    }
  }
  return out;
}

}  // namespace

std::string GroundingOptions::Check() const {
  std::ostringstream err;
  if (!(min_score > 0.0 && min_score <= 1.0)) {
    err << "min_score must be in (0, 1], got " << min_score;
  } else if (!(ambiguity_margin >= 0.0 && ambiguity_margin < 1.0)) {
    err << "ambiguity_margin must be in [0, 1), got " << ambiguity_margin;
  } else if (max_closest < 0) {
    err << "max_closest must be >= 0, got " << max_closest;
  }
  return err.str();
}

const char* GroundingStatusName(GroundingStatus status) {
  switch (status) {
    case GroundingStatus::kOk:
      return "ok";
    case GroundingStatus::kAmbiguous:
      return "ambiguous";
    case GroundingStatus::kUnknown:
      return "unknown";
  }
  return "unknown";
}

std::vector<std::string> NormalizeWords(std::string_view text) {
  std::vector<std::string> words = Tokenize(text);
  for (auto& w : words) w = BaseNoun(w);
  words = ApplySynonyms(words);
  std::vector<std::string> out;
  for (auto& w : words) {
    if (FillerWords().count(w) == 0) out.push_back(w);
  }
  // A name made only of filler ("the thing") keeps its words, so it can still be referred to.
  if (out.empty()) return words;
  return out;
}

double GroundingScore(std::string_view expression, std::string_view name) {
  return ScoreWords(NormalizeWords(expression), NormalizeWords(name)).score;
}

GroundingResult Ground(std::string_view expression, const std::vector<NamedObject>& objects,
                       const GroundingOptions& options) {
  GroundingResult result;
  result.expression_words = NormalizeWords(expression);
  struct Scored {
    Candidate candidate;
    WordScore words;
    // Plausible: a good enough score, or a name holding every word of the expression exactly
    // ("the cylinder" for "yellow gas cylinder", however long the name).
    bool plausible = false;
  };
  std::vector<Scored> scored;
  for (const NamedObject& object : objects) {
    const WordScore w = ScoreWords(result.expression_words, NormalizeWords(object.name));
    scored.push_back({{object.id, object.name, w.score},
                      w,
                      w.score > 0.0 && (w.score >= options.min_score || w.covers_exactly)});
  }
  // The lexicon only when no taught name matches the words as said: it is evidence, never an
  // authority over a name ("the machine" is the washing machine, not the generator that WordNet
  // calls a machine). A synonym may cover the expression as a word of the name does ("the cask"
  // for "blue barrel"); a hypernym must score min_score on its own.
  if (std::none_of(scored.begin(), scored.end(), [](const Scored& s) { return s.plausible; })) {
    for (size_t i = 0; i < objects.size(); ++i) {
      Scored& s = scored[i];
      bool synonym = false;
      const WordScore lexical =
          LexicalScore(result.expression_words, NormalizeWords(objects[i].name), &synonym);
      // Only evidence that makes the name plausible counts; the closest names of an unknown
      // expression stay those of its words.
      // Every word of the expression must be accounted for: "the tool box" is not the drill
      // because a drill is a tool.
      const bool plausible = lexical.covers && (lexical.score >= options.min_score ||
                                                (synonym && lexical.covers_exactly));
      if (lexical.score <= s.words.score || !plausible) continue;
      s.words = lexical;
      s.candidate.score = lexical.score;
      s.plausible = true;
    }
  }
  std::stable_sort(scored.begin(), scored.end(), [](const Scored& a, const Scored& b) {
    if (a.candidate.score != b.candidate.score) return a.candidate.score > b.candidate.score;
    return a.candidate.name < b.candidate.name;
  });
  const auto best_it =
      std::find_if(scored.begin(), scored.end(), [](const Scored& s) { return s.plausible; });
  if (best_it == scored.end()) {
    result.status = GroundingStatus::kUnknown;
    for (const Scored& s : scored) {
      if (static_cast<int>(result.candidates.size()) >= options.max_closest) break;
      if (s.candidate.score > 0.0) result.candidates.push_back(s.candidate);
    }
    return result;
  }
  const Scored& best = *best_it;
  auto ok = [&](const Candidate& object) {
    // A word of the expression that the object's name lacks but another object's name has
    // ("the tire off the red truck" is not plainly the red truck): ask.
    std::vector<Candidate> others = NamedByTheRest(result.expression_words, object, objects);
    if (!others.empty()) {
      result.status = GroundingStatus::kAmbiguous;
      result.candidates = {object};
      result.candidates.insert(result.candidates.end(), others.begin(), others.end());
      return result;
    }
    result.status = GroundingStatus::kOk;
    result.object = object;
    for (const Scored& s : scored) {
      if (s.plausible) result.candidates.push_back(s.candidate);
    }
    return result;
  };
  // A unique exact match wins over near matches ("tire pallet" when "tire palette" also exists).
  const int exact = static_cast<int>(std::count_if(
      scored.begin(), scored.end(), [](const Scored& s) { return s.candidate.score >= 1.0; }));
  if (best.candidate.score >= 1.0 && exact == 1) return ok(best.candidate);

  // Several names hold every word of the expression equally well ("the graffiti" for "chicken
  // graffiti" and "old man graffiti"): nothing in the expression tells them apart.
  std::vector<Candidate> close;
  if (best.words.covers) {
    double most = 0.0;
    for (const Scored& s : scored) {
      if (s.plausible && s.words.covers) most = std::max(most, s.words.matched);
    }
    for (const Scored& s : scored) {
      if (s.plausible && s.words.covers && s.words.matched >= most - 0.01) {
        close.push_back(s.candidate);
      }
    }
  }
  if (close.size() < 2) {
    close.clear();
    for (const Scored& s : scored) {
      if (s.plausible && best.candidate.score - s.candidate.score <= options.ambiguity_margin) {
        close.push_back(s.candidate);
      }
    }
  }
  if (close.size() == 1) return ok(close[0]);
  result.status = GroundingStatus::kAmbiguous;
  result.candidates = close;
  return result;
}

}  // namespace reacq::planner
