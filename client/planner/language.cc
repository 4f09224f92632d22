#include "client/planner/language.h"

#include <algorithm>
#include <cctype>
#include <sstream>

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
  for (size_t i = begin; i < end; ++i) {
    if (!s.empty()) s += ' ';
    s += words[i];
  }
  return s;
}

// Lower case, punctuation to spaces, contractions expanded ("where's" -> "where is").
Words Tokenize(std::string_view text) {
  std::string cleaned;
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (std::isalnum(c) || c == '\'' || c >= 0x80) {
      cleaned.push_back(static_cast<char>(std::tolower(c)));
    } else {
      cleaned.push_back(' ');
    }
  }
  Words out;
  for (std::string w : Split(cleaned)) {
    auto ends_with = [&w](const std::string& suffix) {
      return w.size() > suffix.size() &&
             w.compare(w.size() - suffix.size(), suffix.size(), suffix) == 0;
    };
    if (ends_with("n't")) {
      out.push_back(w == "can't" ? "can" : w == "won't" ? "will" : w.substr(0, w.size() - 3));
      out.push_back("not");
    } else if (ends_with("'s")) {
      const std::string base = w.substr(0, w.size() - 2);
      out.push_back(base);
      static const Words kIsContractions = {"where", "what", "who",   "how",
                                            "that",  "it",   "there", "here"};
      if (std::find(kIsContractions.begin(), kIsContractions.end(), base) !=
          kIsContractions.end()) {
        out.push_back("is");
      }
    } else if (ends_with("'re")) {
      out.push_back(w.substr(0, w.size() - 3));
      out.push_back("are");
    } else if (ends_with("'d")) {
      out.push_back(w.substr(0, w.size() - 2));
      out.push_back("would");
    } else if (ends_with("'ll")) {
      out.push_back(w.substr(0, w.size() - 3));
      out.push_back("will");
    } else {
      w.erase(std::remove(w.begin(), w.end(), '\''), w.end());
      if (!w.empty()) out.push_back(w);
    }
  }
  return out;
}

bool StartsWith(const Words& words, size_t at, const Words& phrase) {
  if (at + phrase.size() > words.size()) return false;
  return std::equal(phrase.begin(), phrase.end(), words.begin() + static_cast<std::ptrdiff_t>(at));
}

// Politeness and sequencing around the command proper.
void StripPoliteness(Words* words) {
  static const std::vector<Words> kPrefixes = {{"i", "would", "like", "you", "to"},
                                               {"i", "want", "you", "to"},
                                               {"i", "need", "you", "to"},
                                               {"can", "you", "please"},
                                               {"could", "you", "please"},
                                               {"would", "you", "please"},
                                               {"can", "you"},
                                               {"could", "you"},
                                               {"would", "you"},
                                               {"will", "you"},
                                               {"can", "u"},
                                               {"go", "and"},
                                               {"and", "then"},
                                               {"try", "to"},
                                               {"please"},
                                               {"kindly"},
                                               {"hey"},
                                               {"hi"},
                                               {"ok"},
                                               {"okay"},
                                               {"robot"},
                                               {"reacq"},
                                               {"now"},
                                               {"then"},
                                               {"and"},
                                               {"first"},
                                               {"next"},
                                               {"so"}};
  static const std::vector<Words> kSuffixes = {{"thank", "you"}, {"right", "now"}, {"for", "me"},
                                               {"please"},       {"now"},          {"quickly"},
                                               {"thanks"},       {"asap"},         {"robot"}};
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
}

// Where a put/place sends its object, longest first so that "on top of" wins over "on".
const std::vector<Words>& Prepositions() {
  static const std::vector<Words> kPreps = {{"on", "top", "of"},
                                            {"in", "front", "of"},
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

struct Template {
  const char* pattern;  // literal words, X (object), Y (destination), PREP (a preposition)
  Action action;
};

// Tried in order: more specific phrasings before the general ones they would shadow.
const std::vector<Template>& Templates() {
  static const std::vector<Template> kTemplates = {
      // where is
      {"where is X", Action::kWhereIs},
      {"where are X", Action::kWhereIs},
      {"where was X", Action::kWhereIs},
      {"where were X", Action::kWhereIs},
      {"where did you last see X", Action::kWhereIs},
      {"where did you see X", Action::kWhereIs},
      {"where have you seen X", Action::kWhereIs},
      {"where can i find X", Action::kWhereIs},
      {"where do i find X", Action::kWhereIs},
      {"do you know where X is", Action::kWhereIs},
      {"do you know where X are", Action::kWhereIs},
      {"tell me where X is", Action::kWhereIs},
      {"tell me where X are", Action::kWhereIs},
      {"show me where X is", Action::kWhereIs},
      {"have you seen X", Action::kWhereIs},
      {"did you see X", Action::kWhereIs},
      {"locate X", Action::kWhereIs},
      // go to
      {"take me to X", Action::kGoTo},
      {"go over to X", Action::kGoTo},
      {"go up to X", Action::kGoTo},
      {"go to X", Action::kGoTo},
      {"go near X", Action::kGoTo},
      {"go towards X", Action::kGoTo},
      {"go toward X", Action::kGoTo},
      {"drive up to X", Action::kGoTo},
      {"drive over to X", Action::kGoTo},
      {"drive to X", Action::kGoTo},
      {"move to X", Action::kGoTo},
      {"move towards X", Action::kGoTo},
      {"navigate to X", Action::kGoTo},
      {"head over to X", Action::kGoTo},
      {"head to X", Action::kGoTo},
      {"head for X", Action::kGoTo},
      {"come to X", Action::kGoTo},
      {"approach X", Action::kGoTo},
      {"visit X", Action::kGoTo},
      // find
      {"look for X", Action::kFind},
      {"search for X", Action::kFind},
      {"find me X", Action::kFind},
      {"find X", Action::kFind},
      {"show me X", Action::kFind},
      {"is there X", Action::kFind},
      {"spot X", Action::kFind},
      // bring
      {"bring me X", Action::kBring},
      {"bring X to me", Action::kBring},
      {"bring X here", Action::kBring},
      {"bring X over here", Action::kBring},
      {"bring X back", Action::kBring},
      {"bring X over to Y", Action::kBring},
      {"bring X to Y", Action::kBring},
      {"bring X", Action::kBring},
      {"fetch me X", Action::kBring},
      {"fetch X", Action::kBring},
      {"get me X", Action::kBring},
      {"go get me X", Action::kBring},
      {"deliver X to Y", Action::kBring},
      {"carry X to Y", Action::kBring},
      {"take X over to Y", Action::kBring},
      {"take X to Y", Action::kBring},
      {"move X to Y", Action::kBring},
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
      // pick up
      {"pick up X", Action::kPickUp},
      {"pick X up", Action::kPickUp},
      {"pickup X", Action::kPickUp},
      {"go get X", Action::kPickUp},
      {"go grab X", Action::kPickUp},
      {"grab X", Action::kPickUp},
      {"grasp X", Action::kPickUp},
      {"lift up X", Action::kPickUp},
      {"lift X", Action::kPickUp},
      {"collect X", Action::kPickUp},
      {"take X", Action::kPickUp},
      {"get X", Action::kPickUp},
      {"pick X", Action::kPickUp},
  };
  return kTemplates;
}

struct Captures {
  size_t x_begin = 0, x_end = 0, y_begin = 0, y_end = 0;
  bool has_y = false;
};

// Matches words[wi..] against pattern[pi..]; variables take the fewest words that let the
// rest match (so "put X on Y" splits at the first preposition that works).
bool Match(const Words& pattern, size_t pi, const Words& words, size_t wi, Captures* cap) {
  if (pi == pattern.size()) return wi == words.size();
  const std::string& tok = pattern[pi];
  if (tok == "X" || tok == "Y") {
    for (size_t end = wi + 1; end <= words.size(); ++end) {
      if (tok == "X") {
        cap->x_begin = wi;
        cap->x_end = end;
      } else {
        cap->y_begin = wi;
        cap->y_end = end;
        cap->has_y = true;
      }
      if (Match(pattern, pi + 1, words, end, cap)) return true;
    }
    return false;
  }
  if (tok == "PREP") {
    for (const Words& prep : Prepositions()) {
      if (StartsWith(words, wi, prep) && Match(pattern, pi + 1, words, wi + prep.size(), cap)) {
        return true;
      }
    }
    return false;
  }
  return wi < words.size() && words[wi] == tok && Match(pattern, pi + 1, words, wi + 1, cap);
}

bool IsPronoun(const Words& words, size_t begin, size_t end) {
  static const std::vector<Words> kPronouns = {
      {"it"},         {"that"},        {"this"},        {"them"},        {"those"},
      {"these"},      {"this", "one"}, {"that", "one"}, {"the", "same"}, {"the", "same", "one"},
      {"it", "again"}};
  const Words phrase(words.begin() + static_cast<std::ptrdiff_t>(begin),
                     words.begin() + static_cast<std::ptrdiff_t>(end));
  return std::find(kPronouns.begin(), kPronouns.end(), phrase) != kPronouns.end();
}

// True when the expression has a word that is not an article ("pick up the" names nothing).
bool NamesSomething(const std::string& expression) {
  static const Words kArticles = {"the", "a", "an", "some", "my", "your", "that", "this"};
  for (const std::string& w : Split(expression)) {
    if (std::find(kArticles.begin(), kArticles.end(), w) == kArticles.end()) return true;
  }
  return false;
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
  }
  return "find";
}

std::vector<std::string> SupportedPhrasings() {
  return {"pick up X / grab X / take X / get X",
          "go to X / drive to X / navigate to X / approach X / take me to X",
          "where is X / where did you see X / have you seen X / locate X",
          "find X / look for X / search for X / show me X",
          "bring X [to Y] / bring me X / fetch X / take X to Y",
          "put X on|in|onto|into|next to|... Y / place X on Y / drop X at Y / load X onto Y",
          "(X may be \"it\"; \"please\", \"can you\", \"robot,\" are ignored)"};
}

StatusOr<ParsedCommand> ParseCommand(std::string_view text) {
  Words words = Tokenize(text);
  StripPoliteness(&words);
  if (words.empty()) return InvalidArgument("empty command");
  for (const Template& t : Templates()) {
    const Words pattern = Split(t.pattern);
    Captures cap;
    if (!Match(pattern, 0, words, 0, &cap)) continue;
    ParsedCommand cmd;
    cmd.action = t.action;
    Words verb;
    for (const std::string& tok : pattern) {
      if (tok != "X" && tok != "Y" && tok != "PREP") verb.push_back(tok);
    }
    cmd.verb = JoinWords(verb, 0, verb.size());
    cmd.object = JoinWords(words, cap.x_begin, cap.x_end);
    cmd.object_is_pronoun = IsPronoun(words, cap.x_begin, cap.x_end);
    if (cap.has_y) cmd.destination = JoinWords(words, cap.y_begin, cap.y_end);
    if (!cmd.object_is_pronoun && !NamesSomething(cmd.object)) {
      return InvalidArgument("\"" + std::string(text) + "\" names no object to " + cmd.verb);
    }
    if (cap.has_y &&
        (!NamesSomething(cmd.destination) || IsPronoun(words, cap.y_begin, cap.y_end))) {
      return InvalidArgument("\"" + std::string(text) + "\" names no destination");
    }
    return cmd;
  }
  std::string help = "no action recognised in \"" + std::string(text) + "\"; understood: ";
  const auto phrasings = SupportedPhrasings();
  for (size_t i = 0; i + 1 < phrasings.size(); ++i) {
    help += (i ? "; " : "") + phrasings[i];
  }
  return InvalidArgument(help);
}

}  // namespace reacq::planner
