#ifndef RSP_CORE_COMMON_STATUS_H_
#define RSP_CORE_COMMON_STATUS_H_

#include <string>
#include <utility>

namespace rsp::core {

// Errors a caller can cause (bad options, non-finite data, time going backwards). The server maps
// the codes one to one onto gRPC status codes, so they are named after them.
enum class StatusCode {
  kOk,
  kInvalidArgument,
  kFailedPrecondition,
  kNotFound,
  kAlreadyExists,
  kResourceExhausted,
  kUnavailable,
  kDataLoss,  // The work finished, but some of its input was lost on the way.
  kOutOfRange,
  kPermissionDenied,
};

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }
  static Status InvalidArgument(std::string message) {
    return {StatusCode::kInvalidArgument, std::move(message)};
  }
  static Status FailedPrecondition(std::string message) {
    return {StatusCode::kFailedPrecondition, std::move(message)};
  }

  static Status NotFound(std::string message) {
    return {StatusCode::kNotFound, std::move(message)};
  }
  static Status ResourceExhausted(std::string message) {
    return {StatusCode::kResourceExhausted, std::move(message)};
  }
  static Status Unavailable(std::string message) {
    return {StatusCode::kUnavailable, std::move(message)};
  }
  static Status DataLoss(std::string message) {
    return {StatusCode::kDataLoss, std::move(message)};
  }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// Returns early from the enclosing function when `expr` is not OK.
#define RSP_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::rsp::core::Status rsp_status_ = (expr);  \
    if (!rsp_status_.ok()) return rsp_status_; \
  } while (false)

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_STATUS_H_
