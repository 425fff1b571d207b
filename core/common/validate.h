#ifndef RSP_CORE_COMMON_VALIDATE_H_
#define RSP_CORE_COMMON_VALIDATE_H_

#include <cmath>
#include <string>

#include "core/common/status.h"

// Small checks shared by every options struct's Validate(); each names the offending field.
namespace rsp::core {

inline Status CheckFinite(double value, const std::string& field) {
  if (!std::isfinite(value)) return Status::InvalidArgument(field + " must be finite");
  return Status::Ok();
}

inline Status CheckPositive(double value, const std::string& field) {
  if (!std::isfinite(value) || value <= 0.0) {
    return Status::InvalidArgument(field + " must be > 0, got " + std::to_string(value));
  }
  return Status::Ok();
}

inline Status CheckNonNegative(double value, const std::string& field) {
  if (!std::isfinite(value) || value < 0.0) {
    return Status::InvalidArgument(field + " must be >= 0, got " + std::to_string(value));
  }
  return Status::Ok();
}

inline Status CheckLess(double low, double high, const std::string& low_field,
                        const std::string& high_field) {
  if (!(low < high)) {
    return Status::InvalidArgument(low_field + " (" + std::to_string(low) + ") must be < " +
                                   high_field + " (" + std::to_string(high) + ")");
  }
  return Status::Ok();
}

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_VALIDATE_H_
