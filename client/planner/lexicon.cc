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

std::vector<LexicalAlternative> Lexicon::Synonyms(const std::vector<std::string>& phrase) const {
  std::vector<LexicalAlternative> out;
  if (!available_ || phrase.empty()) return out;
  static std::map<std::string, std::vector<LexicalAlternative>> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  std::set<std::vector<std::string>> seen = {phrase};
  SynsetPtr senses = findtheinfo_ds(key.data(), NOUN, SYNS, ALLSENSES);
  int sense = 0;
  for (SynsetPtr s = senses; s != nullptr && sense < options_.max_synonym_senses;
       s = s->nextss, ++sense) {
    for (int i = 0; i < s->wcount; ++i) {
      std::vector<std::string> words = SplitLemma(s->words[i]);
      if (!words.empty() && seen.insert(words).second) out.push_back({words, 0});
    }
  }
  if (senses != nullptr) free_syns(senses);
  cache[key] = out;
  return out;
}

std::vector<LexicalAlternative> Lexicon::Hypernyms(const std::vector<std::string>& phrase) const {
  std::vector<LexicalAlternative> out;
  if (!available_ || phrase.empty()) return out;
  static std::map<std::string, std::vector<LexicalAlternative>> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  std::set<std::vector<std::string>> seen = {phrase};
  // -HYPERPTR: the hypernyms recursively, each sense's chain through ptrlist.
  SynsetPtr senses = findtheinfo_ds(key.data(), NOUN, -HYPERPTR, ALLSENSES);
  int sense = 0;
  for (SynsetPtr s = senses; s != nullptr && sense < options_.max_hypernym_senses;
       s = s->nextss, ++sense) {
    int depth = 1;
    for (SynsetPtr h = s->ptrlist; h != nullptr && depth <= options_.max_hypernym_depth;
         h = h->ptrlist, ++depth) {
      for (int i = 0; i < h->wcount; ++i) {
        std::vector<std::string> words = SplitLemma(h->words[i]);
        if (!words.empty() && seen.insert(words).second) out.push_back({words, depth});
      }
    }
  }
  if (senses != nullptr) free_syns(senses);
  cache[key] = out;
  return out;
}

bool Lexicon::IsNoun(const std::vector<std::string>& phrase) const {
  if (!available_ || phrase.empty()) return false;
  static std::map<std::string, bool> cache;
  std::string key = Joined(phrase);
  std::lock_guard<std::mutex> lock(WordNetMutex());
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  SynsetPtr senses = findtheinfo_ds(key.data(), NOUN, SYNS, ALLSENSES);
  const bool noun = senses != nullptr;
  if (senses != nullptr) free_syns(senses);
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
