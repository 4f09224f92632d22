// gMock matchers for Status / StatusOr: tests match the specific code and a message fragment,
// never just "not OK" (STYLE.md).
#pragma once

#include <ostream>
#include <string>

#include <gmock/gmock.h>

#include "core/common/status.h"

namespace reacq {

inline void PrintTo(const Status& s, std::ostream* os) { *os << s.ToString(); }
template <typename T>
void PrintTo(const StatusOr<T>& s, std::ostream* os) {
  *os << (s.ok() ? std::string("OK (with a value)") : s.status().ToString());
}
inline void PrintTo(StatusCode c, std::ostream* os) { *os << StatusCodeName(c); }

namespace testing {

inline const Status& GetStatus(const Status& s) { return s; }
template <typename T>
const Status& GetStatus(const StatusOr<T>& s) {
  return s.status();
}

// StatusIs(StatusCode::kInvalidArgument, HasSubstr("3 points")).
MATCHER_P2(StatusIs, code, message_matcher,
           std::string(negation ? "isn't " : "is ") + StatusCodeName(code)) {
  const Status& s = GetStatus(arg);
  *result_listener << "status is " << s.ToString();
  if (s.code() != code) return false;
  return ::testing::ExplainMatchResult(message_matcher, s.message(), result_listener);
}

MATCHER(IsOk, negation ? "isn't OK" : "is OK") {
  const Status& s = GetStatus(arg);
  *result_listener << "status is " << s.ToString();
  return s.ok();
}

// Case-insensitive substring.
MATCHER_P(HasSubstrNoCase, fragment, "contains (any case) \"" + std::string(fragment) + "\"") {
  std::string a = arg, f = fragment;
  for (auto& c : a) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (auto& c : f) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return a.find(f) != std::string::npos;
}

}  // namespace testing
}  // namespace reacq

#define ASSERT_OK(expr) ASSERT_THAT((expr), ::reacq::testing::IsOk())
#define EXPECT_OK(expr) EXPECT_THAT((expr), ::reacq::testing::IsOk())
