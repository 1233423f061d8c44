// Status and Result<T>: the way expected failures travel through fleetmap.
//
// Codes follow abseil's canonical set so they map onto HTTP without guessing:
//   InvalidArgument -> 400, NotFound -> 404, AlreadyExists / Aborted /
//   FailedPrecondition -> 409, PermissionDenied -> 403, Unauthenticated -> 401,
//   ResourceExhausted -> 413/429, Unavailable -> 503, DataLoss / Internal -> 500.
// Bugs are asserts; bad input is a Status, never abort() or a print.
#pragma once

#include <cassert>
#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <variant>

namespace fleetmap {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,
  kNotFound,
  kAlreadyExists,
  kFailedPrecondition,  // the system is not in the state the call needs
  kAborted,             // a concurrency conflict: retry on the new state
  kOutOfRange,
  kPermissionDenied,
  kUnauthenticated,
  kResourceExhausted,
  kUnavailable,
  kDataLoss,  // stored or received bytes are corrupt
  kInternal,
  kUnimplemented,
};

const char* status_code_name(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  std::string to_string() const;

  // Prefixes the message with context, keeping the code: "import map.pcd: ...".
  Status with_context(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

std::ostream& operator<<(std::ostream& os, const Status& status);

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status AlreadyExists(std::string m) { return {StatusCode::kAlreadyExists, std::move(m)}; }
inline Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status Aborted(std::string m) { return {StatusCode::kAborted, std::move(m)}; }
inline Status OutOfRange(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status PermissionDenied(std::string m) { return {StatusCode::kPermissionDenied, std::move(m)}; }
inline Status Unauthenticated(std::string m) { return {StatusCode::kUnauthenticated, std::move(m)}; }
inline Status ResourceExhausted(std::string m) { return {StatusCode::kResourceExhausted, std::move(m)}; }
inline Status Unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status Unimplemented(std::string m) { return {StatusCode::kUnimplemented, std::move(m)}; }

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    assert(!status_.ok() && "Result constructed from an OK status without a value");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  T& value() & {
    assert(ok());
    return *value_;
  }
  const T& value() const& {
    assert(ok());
    return *value_;
  }
  T&& value() && {
    assert(ok());
    return std::move(*value_);
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace fleetmap

// Early return of a failed Status / Result from the enclosing function.
#define FLEETMAP_RETURN_IF_ERROR(expr)              \
  do {                                              \
    ::fleetmap::Status fleetmap_status_ = (expr);   \
    if (!fleetmap_status_.ok()) return fleetmap_status_; \
  } while (0)

#define FLEETMAP_CONCAT_INNER(a, b) a##b
#define FLEETMAP_CONCAT(a, b) FLEETMAP_CONCAT_INNER(a, b)
#define FLEETMAP_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                   \
  if (!tmp.ok()) return tmp.status();                  \
  lhs = std::move(tmp).value()
// FLEETMAP_ASSIGN_OR_RETURN(auto info, store.map_info("x"));
#define FLEETMAP_ASSIGN_OR_RETURN(lhs, expr) \
  FLEETMAP_ASSIGN_OR_RETURN_IMPL(FLEETMAP_CONCAT(fleetmap_result_, __LINE__), lhs, expr)
