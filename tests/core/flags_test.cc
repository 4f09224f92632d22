// core/common/flags.h: the flags layer every program parses its command line with.
#include "core/common/flags.h"

#include <gtest/gtest.h>

#include <sstream>

namespace reacq::flags {
namespace {

struct Result {
  std::optional<int> exit;
  std::string out, err;
};

struct Values {
  std::string name;
  int count = 1;
  double fps = 0;
  bool json = false;
  std::vector<std::string> cameras;
  std::vector<std::string> words;
};

Result RunProg(const std::vector<std::string>& args, Values* v) {
  Parser parser("prog", "Usage: prog [options]\nExit status: 0 ok\n");
  CLI::App& app = parser.app();
  app.add_option("--name", v->name)->check(NonEmpty());
  app.add_option("--count", v->count)->check(IntInRange(1, 10));
  app.add_option("--fps", v->fps)->check(NumberAtLeast(0));
  app.add_flag("--json", v->json);
  app.add_option("--camera", v->cameras)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("WORDS", v->words);
  parser.AddCheck([v] { return v->name == "bad" ? "--name may not be bad" : ""; });
  std::ostringstream out, err;
  Result r;
  r.exit = parser.Parse(args, out, err);
  r.out = out.str();
  r.err = err.str();
  return r;
}

TEST(Flags, BothValueForms) {
  Values v;
  const Result r = RunProg({"--name", "a b", "--count=3", "--fps=2.5", "--json", "go", "home"}, &v);
  EXPECT_FALSE(r.exit.has_value()) << r.err;
  EXPECT_EQ(v.name, "a b");
  EXPECT_EQ(v.count, 3);
  EXPECT_EQ(v.fps, 2.5);
  EXPECT_TRUE(v.json);
  EXPECT_EQ(v.words, (std::vector<std::string>{"go", "home"}));
}

TEST(Flags, RepeatableOptionTakesOneValueEach) {
  Values v;
  const Result r = RunProg({"--camera", "front", "--camera=back", "go", "--", "-x"}, &v);
  EXPECT_FALSE(r.exit.has_value()) << r.err;
  EXPECT_EQ(v.cameras, (std::vector<std::string>{"front", "back"}));
  EXPECT_EQ(v.words, (std::vector<std::string>{"go", "-x"}));  // after --: positional
}

TEST(Flags, NegativeNumbersAreValues) {
  Values v;
  const Result r = RunProg({"--fps", "-1"}, &v);  // a value (then refused by its check)
  ASSERT_TRUE(r.exit.has_value());
  EXPECT_EQ(r.err, "prog: --fps: needs a number >= 0, got \"-1\" (prog --help)\n");
  Values w;
  EXPECT_FALSE(RunProg({"--", "--name=", "-2"}, &w).exit.has_value());  // words after --
  EXPECT_EQ(w.words, (std::vector<std::string>{"--name=", "-2"}));
}

TEST(Flags, HelpPrintsTheUsageAndExitsZero) {
  Values v;
  const Result r = RunProg({"--count", "x", "-h"}, &v);
  ASSERT_TRUE(r.exit.has_value());
  EXPECT_EQ(*r.exit, kExitOk);
  EXPECT_EQ(r.out, "Usage: prog [options]\nExit status: 0 ok\n");
  EXPECT_EQ(RunProg({"--", "--help"}, &v).exit, std::nullopt);  // a word, after --
}

TEST(Flags, UsageErrorsExitTwoNamingTheFlag) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--bogus"}, "prog: unknown argument '--bogus' (prog --help)\n"},
      {{"--name"}, "prog: --name needs a value (prog --help)\n"},
      {{"--count", "11"}, "prog: --count: needs an integer in 1..10, got \"11\" (prog --help)\n"},
      {{"--count=2.5"}, "prog: --count: needs an integer in 1..10, got \"2.5\" (prog --help)\n"},
      {{"--fps", "-1"}, "prog: --fps: needs a number >= 0, got \"-1\" (prog --help)\n"},
      {{"--fps=nan"}, "prog: --fps: needs a number >= 0, got \"nan\" (prog --help)\n"},
      {{"--fps=inf"}, "prog: --fps: needs a number >= 0, got \"inf\" (prog --help)\n"},
      {{"--fps=1x"}, "prog: --fps: needs a number >= 0, got \"1x\" (prog --help)\n"},
      {{"--name", "bad"}, "prog: --name may not be bad (prog --help)\n"},
      // An empty "=" value is a missing value, never the next argument taken instead.
      {{"--name=", "go"}, "prog: --name needs a value (prog --help)\n"},
  };
  for (const auto& [args, message] : cases) {
    Values v;
    const Result r = RunProg(args, &v);
    ASSERT_TRUE(r.exit.has_value()) << args[0];
    EXPECT_EQ(*r.exit, kExitUsage) << args[0];
    EXPECT_EQ(r.err, message);
  }
}

TEST(Flags, ParseQuietlyReportsWithoutPrinting) {
  Parser parser("prog", "usage");
  int n = 0;
  parser.app().add_option("--n", n)->check(IntAtLeast(0));
  EXPECT_EQ(parser.ParseQuietly({"--n=4"}), "");
  EXPECT_EQ(n, 4);
  Parser other("prog", "usage");
  other.app().add_option("--n", n)->check(IntAtLeast(0));
  EXPECT_EQ(other.ParseQuietly({"stray"}), "unexpected argument 'stray'");
}

}  // namespace
}  // namespace reacq::flags
