// Bearer tokens with two scopes (reacq-server --auth-tokens FILE).
//
// The token file holds lines "scope token" with scope `detect` or `admin`; blank lines and lines
// starting with '#' are ignored. When a token file is set, every reacq.v1 call must carry
// `authorization: Bearer TOKEN` metadata:
//   - admin:  Teach, RenameObject, DeleteObject, RegisterCamera (they change the database or
//             the cameras' calibration);
//   - detect: Detect, Watch, QueryByName, ListObjects, GetObject, GetServerInfo (an admin token
//             may call them too);
// grpc.health.v1 and server reflection stay open (they are other services). A call without a
// token (or with a token the file does not hold) gets UNAUTHENTICATED; a valid token without
// the scope gets PERMISSION_DENIED. Tokens are compared in constant time and never logged.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace reacq::server {

enum class Scope { kOpen, kDetect, kAdmin };

const char* ScopeName(Scope scope);

// The scope a reacq.v1 method needs, by its full gRPC name ("/reacq.v1.Reacquisition/Teach").
// A method the table does not know needs admin (closed by default).
Scope RequiredScope(std::string_view full_method);
// True when `full_method` has an entry of its own in the table (for the test that every RPC of
// the service is listed).
bool IsListedMethod(std::string_view full_method);

struct TokenEntry {
  Scope scope = Scope::kDetect;
  std::string token;
};

class TokenTable {
 public:
  TokenTable() = default;
  explicit TokenTable(std::vector<TokenEntry> entries) : entries_(std::move(entries)) {}

  // Parses the text of a token file; `source` (the path) and the line number name a bad line
  // (the token itself is never quoted). INVALID_ARGUMENT for a bad line, an unknown scope, a
  // duplicate token, or a file without any token.
  static StatusOr<TokenTable> Parse(const std::string& text, const std::string& source);
  // NOT_FOUND when unreadable, else Parse.
  static StatusOr<TokenTable> Load(const std::string& path);

  size_t size() const { return entries_.size(); }
  size_t count(Scope scope) const;

  // The outcome of checking one call's `authorization` metadata.
  enum class Outcome { kAllowed, kUnauthenticated, kPermissionDenied };
  // `authorization` is the metadata value ("Bearer TOKEN"), `present` false when the call has
  // none. Compares against every token in constant time for a given length (no early exit).
  Outcome Check(bool present, std::string_view authorization, Scope required) const;

 private:
  std::vector<TokenEntry> entries_;
};

// Constant-time equality for strings of equal length; different lengths are unequal (the
// comparison still reads the whole of `a`).
bool ConstantTimeEquals(std::string_view a, std::string_view b);

}  // namespace reacq::server
