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

// Size-like integers have an upper bound as well: a config must not be able to ask for 10^9
// particles and take the server's memory with it.
inline Status CheckCount(long long value, long long low, long long high, const std::string& field) {
  if (value < low || value > high) {
    return Status::InvalidArgument(field + " must be in [" + std::to_string(low) + ", " +
                                   std::to_string(high) + "], got " + std::to_string(value));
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
