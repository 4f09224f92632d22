#include "server/auth.h"
#include "core/common/text.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

namespace reacq::server {
namespace {

struct MethodScope {
  const char* method;
  Scope scope;
};

// Every RPC of reacq.v1.Reacquisition (tests/server/auth_test.cc checks that the service has no
// method missing here).
constexpr MethodScope kMethodScopes[] = {
    {"/reacq.v1.Reacquisition/Teach", Scope::kAdmin},
    {"/reacq.v1.Reacquisition/RenameObject", Scope::kAdmin},
    {"/reacq.v1.Reacquisition/DeleteObject", Scope::kAdmin},
    {"/reacq.v1.Reacquisition/RegisterCamera", Scope::kAdmin},
    {"/reacq.v1.Reacquisition/Detect", Scope::kDetect},
    {"/reacq.v1.Reacquisition/Watch", Scope::kDetect},
    {"/reacq.v1.Reacquisition/QueryByName", Scope::kDetect},
    {"/reacq.v1.Reacquisition/ListObjects", Scope::kDetect},
    {"/reacq.v1.Reacquisition/GetObject", Scope::kDetect},
    {"/reacq.v1.Reacquisition/GetServerInfo", Scope::kDetect},
};

bool Satisfies(Scope have, Scope need) {
  if (need == Scope::kOpen) return true;
  if (need == Scope::kDetect) return have == Scope::kDetect || have == Scope::kAdmin;
  return have == Scope::kAdmin;
}

}  // namespace

const char* ScopeName(Scope scope) {
  switch (scope) {
    case Scope::kOpen:
      return "open";
    case Scope::kDetect:
      return "detect";
    case Scope::kAdmin:
      return "admin";
  }
  return "?";
}

Scope RequiredScope(std::string_view full_method) {
  for (const MethodScope& m : kMethodScopes) {
    if (full_method == m.method) return m.scope;
  }
  return Scope::kAdmin;
}

bool IsListedMethod(std::string_view full_method) {
  for (const MethodScope& m : kMethodScopes) {
    if (full_method == m.method) return true;
  }
  return false;
}

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  // Reads all of `a` whatever `b` is; the result depends on every byte.
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < a.size(); ++i) {
    const unsigned char y = b.empty() ? 0 : static_cast<unsigned char>(b[i % b.size()]);
    diff |= static_cast<unsigned char>(static_cast<unsigned char>(a[i]) ^ y);
  }
  return diff == 0;
}

StatusOr<TokenTable> TokenTable::Parse(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  int number = 0;
  std::vector<TokenEntry> entries;
  std::set<std::string> seen;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = source + ":" + std::to_string(number);
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::vector<std::string> parts;
    for (std::string f; fields >> f;) parts.push_back(f);
    if (parts.size() != 2) {
      return InvalidArgument(where + ": expected 'scope token' (scope detect or admin), got " +
                             std::to_string(parts.size()) + " field(s)");
    }
    TokenEntry entry;
    if (parts[0] == "detect") {
      entry.scope = Scope::kDetect;
    } else if (parts[0] == "admin") {
      entry.scope = Scope::kAdmin;
    } else {
      return InvalidArgument(where + ": unknown scope '" + parts[0] + "' (detect or admin)");
    }
    for (const char c : parts[1]) {
      if (c < 0x21 || c > 0x7e) {
        return InvalidArgument(where + ": the token has characters outside visible ASCII");
      }
    }
    if (parts[1].size() < 16) {
      return InvalidArgument(where + ": the token is shorter than 16 characters (use e.g. " +
                             "`openssl rand -hex 32`)");
    }
    if (!seen.insert(parts[1]).second) {
      return InvalidArgument(where + ": this token is already listed (each token has one scope)");
    }
    entry.token = parts[1];
    entries.push_back(std::move(entry));
  }
  if (entries.empty()) {
    return InvalidArgument(source + ": no token (lines 'detect TOKEN' or 'admin TOKEN')");
  }
  return TokenTable(std::move(entries));
}

StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read the token file " + path + ": " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  return Parse(text.str(), path);
}

size_t TokenTable::count(Scope scope) const {
  size_t n = 0;
  for (const TokenEntry& e : entries_) n += e.scope == scope ? 1 : 0;
  return n;
}

TokenTable::Outcome TokenTable::Check(bool present, std::string_view authorization,
                                      Scope required) const {
  if (required == Scope::kOpen) return Outcome::kAllowed;
  if (!present) return Outcome::kUnauthenticated;
  constexpr std::string_view kBearer = "Bearer ";
  if (authorization.size() <= kBearer.size() ||
      authorization.substr(0, kBearer.size()) != kBearer) {
    return Outcome::kUnauthenticated;
  }
  const std::string_view token = authorization.substr(kBearer.size());
  // No early exit: every entry is compared, so the time does not say which one matched.
  bool found = false;
  Scope scope = Scope::kDetect;
  for (const TokenEntry& e : entries_) {
    const bool match = ConstantTimeEquals(token, e.token);
    found = found || match;
    if (match) scope = e.scope;
  }
  if (!found) return Outcome::kUnauthenticated;
  return Satisfies(scope, required) ? Outcome::kAllowed : Outcome::kPermissionDenied;
}

}  // namespace reacq::server
