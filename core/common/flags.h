// One flags layer for every program (reacq-server, reacqctl, reacq-stream, reacq-plan,
// reacq-tablet; CLI11, Debian's libcli11-dev): the conventions they share, so that none hand-
// writes its own parser:
//   - "--flag VALUE" and "--flag=VALUE" for every flag that takes a value;
//   - -h/--help prints the program's own usage text (with its exit codes) and exits 0;
//   - a malformed command line prints "PROGRAM: WHAT (PROGRAM --help)" and exits 2 (usage);
//   - numbers are whole-text, finite, and range-checked with a message naming the flag.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

namespace reacq::flags {

inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 2;

class Parser {
 public:
  // `usage`: the full --help text.
  Parser(std::string program, std::string usage);

  CLI::App& app() { return app_; }

  // Parses; std::nullopt to go on, else the exit code to return (help printed to `out`: 0;
  // an error printed to `err`: 2). `args` are without the program name.
  std::optional<int> Parse(std::vector<std::string> args, std::ostream& out, std::ostream& err);
  std::optional<int> Parse(int argc, char** argv, std::ostream& out, std::ostream& err);

  // Parses without printing: "" when parsed (then help() says whether -h/--help was given),
  // else what is wrong ("unknown argument '--x'", "--listen needs a value", "--fps: needs a
  // number >= 0, got \"x\"", or a check's message).
  std::string ParseQuietly(std::vector<std::string> args);
  bool help() const { return help_; }

  // A check run after parsing (cross-flag rules); returns "" or the error message.
  void AddCheck(std::function<std::string()> check) { checks_.push_back(std::move(check)); }

  const std::string& program() const { return program_; }

 private:
  std::string program_;
  std::string usage_;
  CLI::App app_;
  std::vector<std::function<std::string()>> checks_;
  bool help_ = false;
};

// Validators with the messages the programs print: "an integer >= 1", "a number > 0", ...
// Every number must be finite (no nan/inf).
CLI::Validator IntAtLeast(long long low);
CLI::Validator IntInRange(long long low, long long high);
CLI::Validator NumberAtLeast(double low);  // >= low
CLI::Validator NumberAbove(double low);    // > low
CLI::Validator NumberInRange(double low, double high);  // low <= v <= high
CLI::Validator AnyNumber();                // finite
CLI::Validator NonEmpty();

}  // namespace reacq::flags
