#include "client/planner/lexicon.h"

#include <wn.h>

#include <map>
#include <mutex>
#include <set>
#include <sstream>

namespace reacq::planner {
namespace {

std::mutex& WordNetMutex() {
  static std::mutex mutex;
  return mutex;
}

std::string Joined(const std::vector<std::string>& words) {
  std::string s;
  for (const std::string& w : words) s += (s.empty() ? "" : "_") + w;
  return s;
}

std::vector<std::string> SplitLemma(const char* lemma) {
  std::vector<std::string> words;
  std::string w;
  for (const char* p = lemma; *p != '\0'; ++p) {
    const char c = *p;
    if (c == '_' || c == '-' || c == ' ') {
      if (!w.empty()) words.push_back(w);
      w.clear();
    } else {
      w.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
    }
  }
  if (!w.empty()) words.push_back(w);
  return words;
}

}  // namespace

const Lexicon& Lexicon::Get() {
  static const Lexicon lexicon;
  return lexicon;
}

Lexicon::Lexicon() {
  std::lock_guard<std::mutex> lock(WordNetMutex());
  // wninit() is 0 when the database files are found (WNSEARCHDIR, else the packaged path).
  available_ = wninit() == 0;
}

// The noun senses of `key` ("trash_can"), most common first: their synset offsets. libwordnet's
// index and synset readers directly, not findtheinfo_ds, which walks every sense to the root
// of its hierarchy (8-10 ms a word; these take well under 1 ms).
static std::vector<long> NounSenses(const std::string& key) {
  std::vector<long> offsets;
  std::string word = key;
  IndexPtr index = index_lookup(word.data(), NOUN);
  if (index == nullptr) return offsets;
  for (int i = 0; i < index->off_cnt; ++i) offsets.push_back(static_cast<long>(index->offset[i]));
  free_index(index);
  return offsets;
}

std::vector<LexicalAlternative> Lexicon::Synonyms(const std::vector<std::string>& phrase) const {
  std::vector<LexicalAlternative> out;
  if (!available_ || phrase.empty()) return out;
  static std::map<std::string, std::vector<LexicalAlternative>> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  std::set<std::vector<std::string>> seen = {phrase};
  const std::vector<long> senses = NounSenses(key);
  for (size_t k = 0; k < senses.size() && static_cast<int>(k) < options_.max_synonym_senses; ++k) {
    SynsetPtr s = read_synset(NOUN, senses[k], nullptr);
    if (s == nullptr) continue;
    for (int i = 0; i < s->wcount; ++i) {
      std::vector<std::string> words = SplitLemma(s->words[i]);
      if (words.empty() || !seen.insert(words).second) continue;
      out.push_back({words, 0, SenseRankLocked(s->words[i], senses[k])});
    }
    free_synset(s);
  }
  cache[key] = out;
  return out;
}

int Lexicon::SenseRankLocked(const char* lemma, long offset) const {
  std::string key;
  for (const char* p = lemma; *p != '\0'; ++p) {
    key.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(*p))));
  }
  const std::vector<long> senses = NounSenses(key);
  for (size_t k = 0; k < senses.size(); ++k) {
    if (senses[k] == offset) return static_cast<int>(k) + 1;
  }
  return 0;
}

std::vector<LexicalAlternative> Lexicon::Hypernyms(const std::vector<std::string>& phrase) const {
  std::vector<LexicalAlternative> out;
  if (!available_ || phrase.empty()) return out;
  static std::map<std::string, std::vector<LexicalAlternative>> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  std::set<std::vector<std::string>> seen = {phrase};
  const std::vector<long> senses = NounSenses(key);
  // Breadth first from the common senses, level by level, to max_hypernym_depth; each synset is
  // read once (its words for this level, its pointers for the next).
  std::vector<long> level;
  for (size_t k = 0; k < senses.size() && static_cast<int>(k) < options_.max_hypernym_senses; ++k) {
    level.push_back(senses[k]);
  }
  std::set<long> visited(level.begin(), level.end());
  for (int depth = 0; depth <= options_.max_hypernym_depth && !level.empty(); ++depth) {
    std::vector<long> next;
    for (long offset : level) {
      SynsetPtr s = read_synset(NOUN, offset, nullptr);
      if (s == nullptr) continue;
      for (int i = 0; depth > 0 && i < s->wcount; ++i) {
        std::vector<std::string> words = SplitLemma(s->words[i]);
        if (!words.empty() && seen.insert(words).second) out.push_back({words, depth, 0});
      }
      for (int i = 0; depth < options_.max_hypernym_depth && i < s->ptrcount; ++i) {
        if ((s->ptrtyp[i] == HYPERPTR || s->ptrtyp[i] == INSTANCE) && s->ppos[i] == NOUN &&
            visited.insert(s->ptroff[i]).second) {
          next.push_back(s->ptroff[i]);
        }
      }
      free_synset(s);
    }
    level = next;
  }
  cache[key] = out;
  return out;
}

bool Lexicon::IsNoun(const std::vector<std::string>& phrase) const {
  if (!available_ || phrase.empty()) return false;
  static std::map<std::string, bool> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  const bool noun = !NounSenses(key).empty();
  cache[key] = noun;
  return noun;
}

std::string Lexicon::BaseForm(const std::string& noun) const {
  if (!available_ || noun.empty()) return noun;
  static std::map<std::string, std::string> cache;
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(noun); it != cache.end()) return it->second;
  std::string word = noun;
  const char* base = morphstr(word.data(), NOUN);
  std::string result = base != nullptr ? std::string(base) : noun;
  cache[noun] = result;
  return result;
}

}  // namespace reacq::planner
