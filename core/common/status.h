// Status and StatusOr: the error type of every core API. No exception crosses a core API;
// bad input is a Status with a code that says what kind of problem it is (the codes follow
// absl/gRPC so that the server maps them one to one).
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace reacq {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // malformed input: bad image, bad polygon, NaN pose, bad option value
  kNotFound,            // unknown object id / name / camera / frame reference
  kAlreadyExists,       // duplicate object name
  kFailedPrecondition,  // valid request the current state refuses (e.g. too few keypoints)
  kResourceExhausted,   // over a limit
  kUnavailable,         // store temporarily unavailable; a retry may work
  kDataLoss,            // corrupt serialised data or database
  kInternal,            // a bug or an unexpected library failure
  kPermissionDenied,    // the caller may not do this (server: its token's scope)
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "INVALID_ARGUMENT: polygon has 2 points; a gesture needs at least 3".
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status AlreadyExists(std::string m) { return {StatusCode::kAlreadyExists, std::move(m)}; }
inline Status FailedPrecondition(std::string m) {
  return {StatusCode::kFailedPrecondition, std::move(m)};
}
inline Status ResourceExhausted(std::string m) {
  return {StatusCode::kResourceExhausted, std::move(m)};
}
inline Status Unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status PermissionDenied(std::string m) {
  return {StatusCode::kPermissionDenied, std::move(m)};
}

template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(Status status) : status_(std::move(status)) {}  // NOLINT: implicit by design
  StatusOr(T value) : value_(std::move(value)) {}          // NOLINT: implicit by design

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T& operator*() & { return *value_; }
  const T& operator*() const& { return *value_; }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace reacq

// Returns early from the enclosing function with the status of `expr` when it is not OK.
#define REACQ_RETURN_IF_ERROR(expr)            \
  do {                                         \
    ::reacq::Status reacq_status_ = (expr);    \
    if (!reacq_status_.ok()) return reacq_status_; \
  } while (0)
