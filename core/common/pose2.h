#ifndef RSP_CORE_COMMON_POSE2_H_
#define RSP_CORE_COMMON_POSE2_H_

#include <Eigen/Core>
#include <cmath>

#include "core/common/angle.h"

namespace rsp::core {

// A pose in SE(2): position (x, y) in metres and heading theta in radians, wrapped to [-pi, pi).
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;

  Eigen::Vector3d vector() const { return {x, y, theta}; }
  Eigen::Vector2d translation() const { return {x, y}; }
  static Pose2 FromVector(const Eigen::Vector3d& v) { return {v.x(), v.y(), WrapAngle(v.z())}; }

  // Maps a point from this pose's frame into the parent frame: p_parent = parent_T_this * p_this.
  Eigen::Vector2d TransformPoint(const Eigen::Vector2d& p_this) const {
    const double c = std::cos(theta), s = std::sin(theta);
    return {x + c * p_this.x() - s * p_this.y(), y + s * p_this.x() + c * p_this.y()};
  }

  // Composition parent_T_child = (*this) * this_T_child.
  Pose2 Compose(const Pose2& this_T_child) const {
    const Eigen::Vector2d p = TransformPoint(this_T_child.translation());
    return {p.x(), p.y(), WrapAngle(theta + this_T_child.theta)};
  }

  // The inverse transform: this_T_parent.
  Pose2 Inverse() const {
    const double c = std::cos(theta), s = std::sin(theta);
    return {-c * x - s * y, s * x - c * y, WrapAngle(-theta)};
  }

  bool IsFinite() const { return std::isfinite(x) && std::isfinite(y) && std::isfinite(theta); }
};

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_POSE2_H_
