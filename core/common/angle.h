#ifndef RSP_CORE_COMMON_ANGLE_H_
#define RSP_CORE_COMMON_ANGLE_H_

#include <cmath>

namespace rsp::core {

constexpr double kPi = 3.14159265358979323846;

// Wraps an angle to [-pi, pi). Every heading and bearing in RSP passes through here.
inline double WrapAngle(double angle) {
  double wrapped = std::fmod(angle + kPi, 2.0 * kPi);
  if (wrapped < 0.0) wrapped += 2.0 * kPi;
  return wrapped - kPi;
}

inline double DegToRad(double degrees) { return degrees * kPi / 180.0; }
inline double RadToDeg(double radians) { return radians * 180.0 / kPi; }

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_ANGLE_H_
