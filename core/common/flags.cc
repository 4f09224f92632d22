#include "core/common/flags.h"

#include <algorithm>
#include <cstdint>
#include <iostream>
#include <sstream>

#include "core/common/numbers.h"

namespace reacq::flags {
namespace {

std::string Text(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

}  // namespace

Parser::Parser(std::string program, std::string usage)
    : program_(std::move(program)), usage_(std::move(usage)), app_("", program_) {
  app_.set_help_flag();  // ours: -h/--help prints `usage`
  app_.add_flag("-h,--help", "this help");
  app_.allow_windows_style_options(false);
}

std::string Parser::ParseQuietly(std::vector<std::string> args) {
  for (const std::string& a : args) {
    if (a == "--") break;
    if (a == "-h" || a == "--help") {
      help_ = true;
      return "";
    }
  }
  // "--name=" with nothing after '=': CLI11 would take the NEXT argument as the value (so
  // "--server= list" would connect to "list"); an empty value is a missing one.
  for (const std::string& a : args) {
    if (a == "--") break;
    if (a.size() > 3 && a.rfind("--", 0) == 0 && a.back() == '=' &&
        a.find('=') == a.size() - 1) {
      return a.substr(0, a.size() - 1) + " needs a value";
    }
  }
  std::reverse(args.begin(), args.end());  // CLI11 takes them in reverse
  try {
    app_.parse(args);
  } catch (const CLI::ExtrasError& e) {
    // "The following argument(s) was/were not expected: A B": the first, as ours say it.
    const std::string what = e.what();
    const size_t colon = what.find(": ");
    std::string first = colon == std::string::npos ? what : what.substr(colon + 2);
    first = first.substr(0, first.find(' '));
    if (first.rfind("-", 0) == 0 && first.size() > 1) return "unknown argument '" + first + "'";
    return "unexpected argument '" + first + "'";
  } catch (const CLI::ArgumentMismatch& e) {
    // "--listen: 1 required TEXT missing": a flag at the end without its value.
    const std::string what = e.what();
    const size_t colon = what.find(':');
    if (what.find("missing") != std::string::npos && colon != std::string::npos) {
      return what.substr(0, colon) + " needs a value";
    }
    return what;
  } catch (const CLI::ParseError& e) {
    return e.what();
  }
  for (const auto& check : checks_) {
    const std::string problem = check();
    if (!problem.empty()) return problem;
  }
  return "";
}

std::optional<int> Parser::Parse(std::vector<std::string> args, std::ostream& out,
                                 std::ostream& err) {
  const std::string problem = ParseQuietly(std::move(args));
  if (help_) {
    out << usage_;
    return kExitOk;
  }
  if (!problem.empty()) {
    err << program_ << ": " << problem << " (" << program_ << " --help)\n";
    return kExitUsage;
  }
  return std::nullopt;
}

std::optional<int> Parser::Parse(int argc, char** argv, std::ostream& out, std::ostream& err) {
  return Parse(std::vector<std::string>(argv + 1, argv + argc), out, err);
}

CLI::Validator IntAtLeast(long long low) {
  return CLI::Validator(
      [low](std::string& v) -> std::string {
        int64_t n = 0;
        if (!ParseInt64(v, &n) || n < low) {
          return "needs an integer >= " + std::to_string(low) + ", got \"" + v + "\"";
        }
        return "";
      },
      "INT>=" + std::to_string(low));
}

CLI::Validator IntInRange(long long low, long long high) {
  return CLI::Validator(
      [low, high](std::string& v) -> std::string {
        int64_t n = 0;
        if (!ParseInt64(v, &n) || n < low || n > high) {
          return "needs an integer in " + std::to_string(low) + ".." + std::to_string(high) +
                 ", got \"" + v + "\"";
        }
        return "";
      },
      "INT in [" + std::to_string(low) + ", " + std::to_string(high) + "]");
}

CLI::Validator NumberAtLeast(double low) {
  return CLI::Validator(
      [low](std::string& v) -> std::string {
        double d = 0;
        if (!ParseDouble(v, &d) || d < low) {
          return "needs a number >= " + Text(low) + ", got \"" + v + "\"";
        }
        return "";
      },
      "NUMBER>=" + Text(low));
}

CLI::Validator NumberAbove(double low) {
  return CLI::Validator(
      [low](std::string& v) -> std::string {
        double d = 0;
        if (!ParseDouble(v, &d) || !(d > low)) {
          return "needs a number > " + Text(low) + ", got \"" + v + "\"";
        }
        return "";
      },
      "NUMBER>" + Text(low));
}

CLI::Validator NumberInRange(double low, double high) {
  return CLI::Validator(
      [low, high](std::string& v) -> std::string {
        double d = 0;
        if (!ParseDouble(v, &d) || d < low || d > high) {
          return "needs a number in " + Text(low) + ".." + Text(high) + ", got \"" + v + "\"";
        }
        return "";
      },
      "NUMBER in [" + Text(low) + ", " + Text(high) + "]");
}

CLI::Validator AnyNumber() {
  return CLI::Validator(
      [](std::string& v) -> std::string {
        double d = 0;
        if (!ParseDouble(v, &d)) return "needs a number, got \"" + v + "\"";
        return "";
      },
      "NUMBER");
}

CLI::Validator NonEmpty() {
  return CLI::Validator(
      [](std::string& v) -> std::string { return v.empty() ? "must not be empty" : ""; }, "TEXT");
}

}  // namespace reacq::flags
