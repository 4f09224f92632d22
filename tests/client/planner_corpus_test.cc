// The planner corpus (tests/client/planner_corpus.txt): every command planned against the
// corpus's fixed world (names, world estimates, image positions) and compared with the plan
// expected. Prints, for each part (tuning, held-out): correct, ambiguous when it should not be,
// refused when it should have acted, confident-wrong (status ok with a wrong plan), and other
// misses. Fails below a part's minimum (95% unless its "part" line says "min P") or on any
// confident-wrong plan anywhere.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "client/planner/lexicon.h"
#include "client/planner/plan.h"
#include "client/planner/syntax.h"
#include "core/common/text.h"

namespace reacq::planner {
namespace {

std::vector<std::string> SplitOn(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(s);
  while (std::getline(in, part, sep)) parts.push_back(Trim(part));
  return parts;
}

struct Case {
  int line = 0;
  std::string part, category, command, expected;
  int64_t context_id = 0;
};

struct Corpus {
  std::vector<WorldObject> objects;
  std::vector<Case> cases;
  std::map<std::string, double> min_correct;  // per part, percent ("part NAME [min P]")
};

Corpus LoadCorpus(const std::string& path) {
  Corpus corpus;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot open " << path;
  std::string line, part, category;
  int64_t context = 0;
  int n = 0;
  const double view = PlanOptions().view_distance_m;
  while (std::getline(in, line)) {
    ++n;
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    if (line.rfind("object ", 0) == 0) {
      const auto fields = SplitOn(line.substr(7), '|');
      std::istringstream head(fields[0]);
      WorldObject o;
      head >> o.id;
      std::getline(head, o.name);
      o.name = Trim(o.name);
      for (size_t i = 1; i < fields.size(); ++i) {
        std::istringstream f(fields[i]);
        std::string kind;
        f >> kind;
        if (kind == "at") {
          double x = 0, y = 0;
          f >> x >> y;
          // The server's estimate: the robot `view` metres before it, looking along +x.
          o.world = WorldPosition{x - view, y, 0.0, 0.0};
        } else if (kind == "image") {
          ImagePosition p;
          f >> p.camera_id >> p.cx >> p.cy >> p.width >> p.height;
          o.image = p;
        }
        EXPECT_FALSE(f.fail()) << "line " << n << ": bad field \"" << fields[i] << "\"";
      }
      corpus.objects.push_back(o);
      continue;
    }
    if (line.rfind("part ", 0) == 0) {
      std::istringstream f(line.substr(5));
      std::string word;
      double min = 95.0;
      f >> part >> word;
      if (word == "min") f >> min;
      EXPECT_FALSE(f.fail() && word == "min") << "line " << n << ": bad part line";
      corpus.min_correct[part] = min;
      continue;
    }
    if (line.rfind("category ", 0) == 0) {
      category = Trim(line.substr(9));
      continue;
    }
    if (line.rfind("context ", 0) == 0) {
      const std::string name = Trim(line.substr(8));
      context = 0;
      for (const WorldObject& o : corpus.objects) {
        if (o.name == name) context = o.id;
      }
      EXPECT_TRUE(name == "none" || context != 0) << "line " << n << ": no object " << name;
      continue;
    }
    const auto bar = line.rfind('|');
    EXPECT_NE(bar, std::string::npos) << "line " << n << ": no expectation";
    if (bar == std::string::npos) continue;
    Case c;
    c.line = n;
    c.part = part;
    c.category = category;
    c.command = Trim(line.substr(0, bar));
    c.expected = Trim(line.substr(bar + 1));
    c.context_id = context;
    corpus.cases.push_back(c);
  }
  return corpus;
}

std::string StepString(const PlanStep& s) {
  std::string out = ActionName(s.action);
  if (s.object.id != 0) out += " " + s.object.name;
  if (s.has_destination && s.destination.id != 0) out += " -> " + s.destination.name;
  return out;
}

// A step as "unknown: ..." expects it: what is not grounded is "?" ("bring engine crate -> ?").
std::string PartialStepString(const PlanStep& s) {
  std::string out = ActionName(s.action);
  if (s.action != Action::kStop) out += " " + (s.object.id != 0 ? s.object.name : "?");
  if (s.has_destination) out += " -> " + (s.destination.id != 0 ? s.destination.name : "?");
  return out;
}

std::string Describe(const Plan& plan) {
  std::ostringstream out;
  out << plan.status << ":";
  for (size_t i = 0; i < plan.steps.size(); ++i) {
    const PlanStep& s = plan.steps[i];
    out << (i ? ";" : "") << " " << StepString(s) << " [" << GroundingStatusName(s.status);
    for (const Candidate& c : s.candidates) {
      out << " " << c.name << "=" << std::setprecision(2) << c.score;
    }
    out << "]";
  }
  if (!plan.message.empty()) out << " (" << plan.message << ")";
  return out.str();
}

std::string Normalize(const std::string& steps) {
  std::string out;
  for (const std::string& s : SplitOn(steps, ';')) out += (out.empty() ? "" : "; ") + s;
  return out;
}

enum class Outcome { kCorrect, kAmbiguousInstead, kRefusedInstead, kConfidentWrong, kOtherMiss };

Outcome Judge(const Case& c, const Plan& plan) {
  const std::string& e = c.expected;
  const bool want_ok = e.rfind("ok:", 0) == 0;
  if (plan.status == "ok") {
    if (!want_ok) return Outcome::kConfidentWrong;
    std::string got;
    for (const PlanStep& s : plan.steps) got += (got.empty() ? "" : "; ") + StepString(s);
    return got == Normalize(e.substr(3)) ? Outcome::kCorrect : Outcome::kConfidentWrong;
  }
  if (want_ok) {
    return plan.status == "ambiguous" ? Outcome::kAmbiguousInstead : Outcome::kRefusedInstead;
  }
  if (e.rfind("ambiguous", 0) == 0) {
    if (plan.status != "ambiguous") return Outcome::kOtherMiss;
    if (e.size() <= 9) return Outcome::kCorrect;
    std::set<std::string> want;
    for (const std::string& n : SplitOn(e.substr(e.find(':') + 1), ',')) want.insert(n);
    for (const PlanStep& s : plan.steps) {
      if (s.status != GroundingStatus::kAmbiguous) continue;
      std::set<std::string> have;
      for (const Candidate& cand : s.candidates) have.insert(cand.name);
      return have == want ? Outcome::kCorrect : Outcome::kOtherMiss;
    }
    return Outcome::kOtherMiss;
  }
  if (e == "unknown") return plan.status == "unknown" ? Outcome::kCorrect : Outcome::kOtherMiss;
  if (e.rfind("unknown:", 0) == 0) {
    // What is known is grounded, and the plan asks about what is not.
    if (plan.status != "unknown" || plan.question.empty()) return Outcome::kOtherMiss;
    std::string got;
    for (const PlanStep& s : plan.steps) got += (got.empty() ? "" : "; ") + PartialStepString(s);
    return got == Normalize(e.substr(8)) ? Outcome::kCorrect : Outcome::kOtherMiss;
  }
  if (e == "refused") return plan.status == "refused" ? Outcome::kCorrect : Outcome::kOtherMiss;
  if (e == "error") {
    return plan.status == "not_understood" ? Outcome::kCorrect : Outcome::kOtherMiss;
  }
  ADD_FAILURE() << "line " << c.line << ": bad expectation \"" << e << "\"";
  return Outcome::kOtherMiss;
}

struct Tally {
  int total = 0, correct = 0, ambiguous = 0, refused = 0, wrong = 0, other = 0;
};

// Plans every command of `file` (in tests/client/) and prints the tallies per part and per
// category; fails below a part's minimum or on any confident-wrong plan.
std::map<std::string, Tally> RunCorpus(const std::string& file, const Corpus& corpus) {
  // The dictionaries load once per process (reacq-plan pays it at its first command that needs
  // them): apart from the time per command.
  static const bool loaded = [] {
    const auto start = std::chrono::steady_clock::now();
    const bool parser = LinkParser::Get().Available();
    const auto parsed = std::chrono::steady_clock::now();
    const bool lexicon = Lexicon::Get().Available();
    const auto end = std::chrono::steady_clock::now();
    std::cout << "dictionaries loaded once: Link Grammar " << (parser ? "" : "(NOT AVAILABLE) ")
              << std::fixed << std::setprecision(1)
              << std::chrono::duration<double, std::milli>(parsed - start).count()
              << " ms, WordNet " << (lexicon ? "" : "(NOT AVAILABLE) ")
              << std::chrono::duration<double, std::milli>(end - parsed).count() << " ms\n";
    return parser && lexicon;
  }();
  EXPECT_TRUE(loaded) << "scripts/install-deps.sh installs Link Grammar's and WordNet's data";
  std::map<std::string, Tally> tallies, categories;
  std::map<int64_t, std::string> names;
  for (const WorldObject& o : corpus.objects) names[o.id] = o.name;
  std::vector<double> ms;  // the planner's time per command: parse and grounding
  for (const Case& c : corpus.cases) {
    const auto start = std::chrono::steady_clock::now();
    const Plan plan = MakePlan(c.command, corpus.objects, c.context_id);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
    // Invariants, whatever the outcome: only known objects; the landmark is never the target.
    for (const PlanStep& s : plan.steps) {
      EXPECT_TRUE(s.object.id == 0 || names.count(s.object.id)) << c.command;
      for (const Candidate& cand : s.candidates) {
        EXPECT_TRUE(names.count(cand.id) && names[cand.id] == cand.name)
            << c.command << ": invented candidate " << cand.name;
      }
      if (s.landmark.id != 0) {
        EXPECT_NE(s.landmark.id, s.object.id) << c.command;
      }
    }
    const Outcome outcome = Judge(c, plan);
    for (Tally* t : {&tallies[c.part], c.category.empty() ? nullptr : &categories[c.category]}) {
      if (t == nullptr) continue;
      ++t->total;
      switch (outcome) {
        case Outcome::kCorrect:
          ++t->correct;
          break;
        case Outcome::kAmbiguousInstead:
          ++t->ambiguous;
          break;
        case Outcome::kRefusedInstead:
          ++t->refused;
          break;
        case Outcome::kConfidentWrong:
          ++t->wrong;
          break;
        case Outcome::kOtherMiss:
          ++t->other;
          break;
      }
    }
    if (outcome != Outcome::kCorrect) {
      static const char* kNames[] = {"correct", "ambiguous instead", "refused instead",
                                     "CONFIDENT-WRONG", "other miss"};
      std::cout << "  miss (" << c.part << ", " << kNames[static_cast<int>(outcome)] << ") " << file
                << ":" << c.line << " \"" << c.command << "\": expected " << c.expected << "; got "
                << Describe(plan) << "\n";
    }
  }
  const auto print = [](const std::string& what, const Tally& t) {
    std::cout << what << ": " << t.total << " commands, " << t.correct << " correct (" << std::fixed
              << std::setprecision(1) << 100.0 * t.correct / std::max(1, t.total) << "%), "
              << t.ambiguous << " ambiguous when they should not be, " << t.refused
              << " refused when they should have acted, " << t.wrong << " confident-wrong, "
              << t.other << " other misses\n";
  };
  int wrong = 0;
  for (const auto& [part, t] : tallies) {
    print("planner corpus, " + part + " part", t);
    wrong += t.wrong;
    EXPECT_GE(100.0 * t.correct / std::max(1, t.total), corpus.min_correct.at(part)) << part;
  }
  for (const auto& [category, t] : categories) print("  category " + category, t);
  // Time per command (the first apart: the first lookups of a world's names in WordNet):
  // issue 34 asks for under 50 ms.
  if (ms.size() > 1) {
    const double first = ms.front();
    size_t slowest = 1;
    for (size_t i = 1; i < ms.size(); ++i) slowest = ms[i] > ms[slowest] ? i : slowest;
    std::cout << file << ": slowest command: \"" << corpus.cases[slowest].command << "\" "
              << std::setprecision(2) << ms[slowest] << " ms\n";
    std::vector<double> rest(ms.begin() + 1, ms.end());
    std::sort(rest.begin(), rest.end());
    double sum = 0;
    for (double v : rest) sum += v;
    const double p95 = rest[static_cast<size_t>(0.95 * static_cast<double>(rest.size() - 1))];
    std::cout << file << ": planner time per command: mean " << std::setprecision(2)
              << sum / static_cast<double>(rest.size()) << " ms, p95 " << p95 << " ms, max "
              << rest.back() << " ms (first command: " << first << " ms)\n";
    EXPECT_LT(p95, 50.0) << file << ": the planner takes too long per command";
  }
  EXPECT_EQ(wrong, 0) << file << ": confident-wrong plans: a wrong object sent with status ok";
  return tallies;
}

TEST(PlannerCorpus, PlansEveryCommandAsExpected) {
  const Corpus corpus =
      LoadCorpus(std::string(REACQ_SOURCE_DIR) + "/tests/client/planner_corpus.txt");
  ASSERT_GE(corpus.objects.size(), 10u);
  EXPECT_GE(corpus.cases.size(), 300u) << "the corpus must hold at least 300 commands";
  std::map<std::string, Tally> tallies = RunCorpus("planner_corpus.txt", corpus);
  ASSERT_TRUE(tallies.count("heldout") && tallies.count("tuning"));
  EXPECT_GE(tallies["heldout"].total, 100);
}

// Issue 34's held-out set: its own world, written before the parser-based planner.
TEST(PlannerCorpus, HeldOut5PlansEveryCommandAsExpected) {
  const Corpus corpus =
      LoadCorpus(std::string(REACQ_SOURCE_DIR) + "/tests/client/planner_corpus_heldout5.txt");
  ASSERT_GE(corpus.objects.size(), 10u);
  EXPECT_GE(corpus.cases.size(), 150u) << "the held-out set must hold at least 150 commands";
  std::map<std::string, Tally> tallies = RunCorpus("planner_corpus_heldout5.txt", corpus);
  ASSERT_TRUE(tallies.count("heldout5"));
}

// Written after held-out set 5 had been used to develop the planner, and run as it was.
TEST(PlannerCorpus, HeldOut6PlansEveryCommandAsExpected) {
  const Corpus corpus =
      LoadCorpus(std::string(REACQ_SOURCE_DIR) + "/tests/client/planner_corpus_heldout6.txt");
  ASSERT_GE(corpus.objects.size(), 10u);
  EXPECT_GE(corpus.cases.size(), 100u);
  std::map<std::string, Tally> tallies = RunCorpus("planner_corpus_heldout6.txt", corpus);
  ASSERT_TRUE(tallies.count("heldout6"));
}

}  // namespace
}  // namespace reacq::planner
