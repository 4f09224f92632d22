// The planner corpus (tests/client/planner_corpus.txt): every command parsed and grounded
// against the corpus's fixed object list, compared with the expected action and grounding.
// Prints the corpus score; fails on any miss.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "client/planner/grounding.h"
#include "client/planner/language.h"

namespace reacq::planner {
namespace {

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> SplitOn(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(s);
  while (std::getline(in, part, sep)) parts.push_back(Trim(part));
  return parts;
}

struct Case {
  int line = 0;
  std::string command, action, target, destination;
};

struct Corpus {
  std::vector<NamedObject> objects;
  std::vector<Case> cases;
};

Corpus LoadCorpus(const std::string& path) {
  Corpus corpus;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "cannot open " << path;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    if (line.rfind("object ", 0) == 0) {
      std::istringstream obj(line.substr(7));
      NamedObject o;
      obj >> o.id;
      std::getline(obj, o.name);
      o.name = Trim(o.name);
      corpus.objects.push_back(o);
      continue;
    }
    const auto parts = SplitOn(line, '|');
    Case c;
    c.line = n;
    c.command = parts.at(0);
    c.action = parts.size() > 1 ? parts[1] : "";
    c.target = parts.size() > 2 ? parts[2] : "";
    c.destination = parts.size() > 3 ? parts[3] : "";
    corpus.cases.push_back(c);
  }
  return corpus;
}

// "" when `result` is what `expected` says, else what differs.
std::string CheckGrounding(const std::string& expression, const std::string& expected,
                           const std::vector<NamedObject>& objects) {
  const GroundingResult r = Ground(expression, objects);
  std::ostringstream got;
  got << GroundingStatusName(r.status);
  if (r.status == GroundingStatus::kOk) got << " " << r.object.name;
  got << " [";
  for (const Candidate& c : r.candidates)
    got << c.name << " " << std::setprecision(2) << c.score << ", ";
  got << "]";
  // Whatever the status, the planner never reports an object outside the list.
  for (const Candidate& c : r.candidates) {
    const bool known = std::any_of(objects.begin(), objects.end(), [&](const NamedObject& o) {
      return o.id == c.id && o.name == c.name;
    });
    if (!known) return "invented candidate " + c.name;
  }
  if (expected.rfind("ok ", 0) == 0) {
    if (r.status == GroundingStatus::kOk && r.object.name == expected.substr(3)) return "";
  } else if (expected.rfind("ambiguous ", 0) == 0) {
    std::set<std::string> want;
    for (const auto& name : SplitOn(expected.substr(10), ';')) want.insert(name);
    std::set<std::string> have;
    for (const Candidate& c : r.candidates) have.insert(c.name);
    if (r.status == GroundingStatus::kAmbiguous && have == want) return "";
  } else if (expected == "unknown") {
    if (r.status == GroundingStatus::kUnknown && r.object.id == 0) return "";
  } else {
    return "bad expectation \"" + expected + "\"";
  }
  return "\"" + expression + "\": expected " + expected + ", got " + got.str();
}

TEST(PlannerCorpus, GroundsEveryCommandAsExpected) {
  const Corpus corpus =
      LoadCorpus(std::string(REACQ_SOURCE_DIR) + "/tests/client/planner_corpus.txt");
  ASSERT_GE(corpus.objects.size(), 10u);
  ASSERT_GE(corpus.cases.size(), 40u) << "the corpus must hold at least 40 commands";
  int passed = 0;
  int ambiguous = 0, unknown = 0;
  for (const Case& c : corpus.cases) {
    ambiguous += c.target.rfind("ambiguous", 0) == 0;
    unknown += c.target == "unknown";
    std::string failure;
    const auto parsed = ParseCommand(c.command);
    if (c.action == "error") {
      if (parsed.ok()) failure = std::string("parsed as ") + ActionName(parsed->action);
    } else if (!parsed.ok()) {
      failure = "not parsed: " + parsed.status().message();
    } else if (c.action != ActionName(parsed->action)) {
      failure = std::string("action ") + ActionName(parsed->action) + ", expected " + c.action;
    } else if (c.target == "it") {
      if (!parsed->object_is_pronoun) failure = "\"" + parsed->object + "\" is not a pronoun";
    } else {
      failure = CheckGrounding(parsed->target(), c.target, corpus.objects);
      if (failure.empty() && !c.destination.empty()) {
        failure = CheckGrounding(parsed->destination, c.destination, corpus.objects);
      }
    }
    if (failure.empty()) {
      ++passed;
    } else {
      ADD_FAILURE() << "planner_corpus.txt:" << c.line << " \"" << c.command << "\": " << failure;
    }
  }
  const double score = 100.0 * passed / static_cast<double>(corpus.cases.size());
  std::cout << "planner corpus score: " << passed << "/" << corpus.cases.size() << " commands ("
            << std::fixed << std::setprecision(1) << score << "%), of which " << ambiguous
            << " ambiguous and " << unknown << " unknown, against " << corpus.objects.size()
            << " objects\n";
  EXPECT_GE(ambiguous, 3);
  EXPECT_GE(unknown, 3);
  EXPECT_EQ(passed, static_cast<int>(corpus.cases.size()));
}

}  // namespace
}  // namespace reacq::planner
