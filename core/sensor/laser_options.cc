#include "core/sensor/laser_options.h"

#include <cmath>
#include <string>

#include "core/common/validate.h"

namespace rsp::core {

namespace {

constexpr double kMaxMountOffsetM = 100.0;

}  // namespace

Status LaserOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckNonNegative(min_range_m, "laser.min_range_m"));
  RSP_RETURN_IF_ERROR(
      CheckLess(min_range_m, max_range_m, "laser.min_range_m", "laser.max_range_m"));
  RSP_RETURN_IF_ERROR(CheckCount(beam_count, 2, kMaxBeams, "laser.beam_count"));
  RSP_RETURN_IF_ERROR(CheckPositive(field_of_view_rad, "laser.field_of_view_rad"));
  if (field_of_view_rad > 2.0 * kPi + 1e-9) {
    return Status::InvalidArgument("laser.field_of_view_rad must be <= 2 pi");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(angular_resolution_rad, "laser.angular_resolution_rad"));
  const double span = angular_resolution_rad * (beam_count - 1);
  if (std::abs(span - field_of_view_rad) > angular_resolution_rad) {
    return Status::InvalidArgument(
        "laser.beam_count, laser.angular_resolution_rad and laser.field_of_view_rad disagree: "
        "(beam_count - 1) * angular_resolution_rad must equal field_of_view_rad");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(range_sigma_m, "laser.range_sigma_m"));
  // A mounting offset is metres on a robot: 1e308 is finite, but its products overflow.
  if (!robot_T_sensor.IsFinite() || std::abs(robot_T_sensor.x) > kMaxMountOffsetM ||
      std::abs(robot_T_sensor.y) > kMaxMountOffsetM || std::abs(robot_T_sensor.theta) > 2 * kPi) {
    return Status::InvalidArgument("laser.robot_t_sensor must be within " +
                                   std::to_string(int(kMaxMountOffsetM)) +
                                   " m of the robot, its theta within 2 pi");
  }
  return Status::Ok();
}

Status LaserOptions::CheckScan(const LaserScan& scan) const {
  const int n = static_cast<int>(scan.ranges.size());
  if (n != beam_count) {
    return Status::InvalidArgument("scan has " + std::to_string(n) +
                                   " beams, laser.beam_count is " + std::to_string(beam_count));
  }
  if (!std::isfinite(scan.angle_min) || !std::isfinite(scan.angle_increment) ||
      std::abs(scan.angle_increment - angular_resolution_rad) > 0.01 * angular_resolution_rad) {
    return Status::InvalidArgument(
        "scan angle_increment does not match laser.angular_resolution_rad");
  }
  for (int i = 0; i < n; ++i) {
    if (std::isnan(scan.ranges[i]) || scan.ranges[i] < 0.0) {
      return Status::InvalidArgument("scan range " + std::to_string(i) + " is NaN or negative");
    }
  }
  if (!scan.intensities.empty()) {
    if (static_cast<int>(scan.intensities.size()) != n) {
      return Status::InvalidArgument("scan has " + std::to_string(scan.intensities.size()) +
                                     " intensities for " + std::to_string(n) + " beams");
    }
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(scan.intensities[i])) {
        return Status::InvalidArgument("scan intensity " + std::to_string(i) + " is not finite");
      }
    }
  }
  return Status::Ok();
}

}  // namespace rsp::core
