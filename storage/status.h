#ifndef PANOLOC_STORAGE_STATUS_H_
#define PANOLOC_STORAGE_STATUS_H_

#include <cstdlib>
#include <optional>
#include <string>
#include <utility>

namespace panoloc::storage {

// Result codes of the storage API. The numbers are gRPC's, so that the daemon can pass them on
// unchanged.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument = 3,     // the caller passed something unusable (bad name, bad value)
  kNotFound = 5,            // no such spot, target, calibration or file
  kAlreadyExists = 6,       // the name is taken
  kFailedPrecondition = 9,  // the database or file cannot be used as it is (newer version, locked)
  kInternal = 13,           // SQLite or the file system failed (disk full, I/O error)
  kDataLoss = 15,           // stored data is corrupt (bad checksum, unparsable, truncated)
};

// Name of a code, e.g. "NOT_FOUND".
const char* StatusCodeName(StatusCode code);

// The outcome of a storage operation: a code and, when not OK, a message a person can read that
// names what went wrong and where.
struct Status {
  StatusCode code = StatusCode::kOk;
  std::string message;

  static Status Ok() { return {}; }
  bool ok() const { return code == StatusCode::kOk; }
  // "NOT_FOUND: no spot named 'kitchen'", or "OK".
  std::string ToString() const;
};

inline Status OkStatus() { return {}; }
inline Status InvalidArgumentError(std::string m) {
  return {StatusCode::kInvalidArgument, std::move(m)};
}
inline Status NotFoundError(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status AlreadyExistsError(std::string m) {
  return {StatusCode::kAlreadyExists, std::move(m)};
}
inline Status FailedPreconditionError(std::string m) {
  return {StatusCode::kFailedPrecondition, std::move(m)};
}
inline Status InternalError(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status DataLossError(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }

// A value or the Status saying why there is none. value() on a non-OK StatusOr is a bug and
// aborts.
template <typename T>
class StatusOr {
 public:
  // Precondition: !status.ok().
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    if (status_.ok()) std::abort();
  }
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }

  const T& value() const& {
    if (!ok()) std::abort();
    return *value_;
  }
  T& value() & {
    if (!ok()) std::abort();
    return *value_;
  }
  T&& value() && {
    if (!ok()) std::abort();
    return std::move(*value_);
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace panoloc::storage

#endif  // PANOLOC_STORAGE_STATUS_H_
