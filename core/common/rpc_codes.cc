#include "core/common/rpc_codes.h"

#include <array>

namespace reacq {

std::string RpcCodeName(int code) {
  static constexpr std::array<const char*, 17> kNames = {
      "OK",           "CANCELLED",          "UNKNOWN",
      "INVALID_ARGUMENT", "DEADLINE_EXCEEDED", "NOT_FOUND",
      "ALREADY_EXISTS",   "PERMISSION_DENIED", "RESOURCE_EXHAUSTED",
      "FAILED_PRECONDITION", "ABORTED",        "OUT_OF_RANGE",
      "UNIMPLEMENTED",    "INTERNAL",          "UNAVAILABLE",
      "DATA_LOSS",        "UNAUTHENTICATED"};
  if (code < 0 || code >= static_cast<int>(kNames.size())) return "CODE_" + std::to_string(code);
  return kNames[static_cast<size_t>(code)];
}

}  // namespace reacq
