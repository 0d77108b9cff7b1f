// Errors as values: every library function that can fail returns a Status or a Result<T>.
// Exceptions never cross the library boundary.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>

#include "meshmosaic/core/printable.h"  // file content quoted in a message goes through printable()

namespace mm {

// Each code maps to one documented process exit code (README "Exit codes").
enum class ErrorCode {
  ok = 0,
  usage = 1,      // bad command-line option or combination
  bad_input = 2,  // unreadable, malformed or unsupported input file or value
  model = 3,      // model file missing, corrupt or not matching its config
  internal = 4,   // a bug or an environment failure (out of memory, write error)
  interrupted = 130,  // stopped by SIGINT (Ctrl-C), the shell's convention 128 + 2
};

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(ErrorCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status ok_status() { return {}; }

  bool ok() const { return code_ == ErrorCode::ok; }
  ErrorCode code() const { return code_; }
  // One line, "<path>: <what is wrong>" when a file is involved.
  const std::string& message() const { return message_; }
  int exit_code() const { return static_cast<int>(code_); }

 private:
  ErrorCode code_ = ErrorCode::ok;
  std::string message_;
};

inline Status usage_error(std::string message) { return {ErrorCode::usage, std::move(message)}; }
inline Status input_error(std::string message) { return {ErrorCode::bad_input, std::move(message)}; }
inline Status model_error(std::string message) { return {ErrorCode::model, std::move(message)}; }
inline Status internal_error(std::string message) { return {ErrorCode::internal, std::move(message)}; }

// A value or the Status that explains why there is none.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit on purpose
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    assert(!status_.ok() && "a Result built from a Status must carry an error");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  T& value() & { assert(ok()); return *value_; }
  const T& value() const& { assert(ok()); return *value_; }
  T&& value() && { assert(ok()); return std::move(*value_); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace mm

#define MM_CONCAT_INNER(a, b) a##b
#define MM_CONCAT(a, b) MM_CONCAT_INNER(a, b)

// Returns the Status of `expr` from the enclosing function if it is an error.
#define MM_RETURN_IF_ERROR(expr)                 \
  do {                                           \
    ::mm::Status mm_status_ = (expr);            \
    if (!mm_status_.ok()) return mm_status_;     \
  } while (0)

// `MM_ASSIGN_OR_RETURN(auto mesh, read_mesh(path));`
#define MM_ASSIGN_OR_RETURN(lhs, expr) MM_ASSIGN_OR_RETURN_IMPL(MM_CONCAT(mm_result_, __LINE__), lhs, expr)
#define MM_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                             \
  if (!tmp.ok()) return tmp.status();            \
  lhs = std::move(tmp).value()
