#ifndef RSP_CORE_SENSOR_LASER_OPTIONS_H_
#define RSP_CORE_SENSOR_LASER_OPTIONS_H_

#include "core/common/angle.h"
#include "core/common/pose2.h"
#include "core/common/status.h"
#include "core/sensor/measurements.h"

namespace rsp::core {

// What the laser rangefinder is and where it sits: the "sensor limits" part of the paper's RSP
// configuration file. Defaults: the paper's Hokuyo URG (180 deg, 0.35 deg, 1 m usable range).
struct LaserOptions {
  static constexpr int kMaxBeams = 100000;  // Planar scanners have at most a few thousand.
  double min_range_m = 0.02;
  double max_range_m = 1.0;
  int beam_count = 513;
  double field_of_view_rad = kPi;
  double angular_resolution_rad = kPi / 512.0;
  double range_sigma_m = 0.01;  // Per-beam range noise, used to weigh the circle fit.
  Pose2 robot_T_sensor;         // Mounting offset of the laser on the robot.

  Status Validate() const;

  // INVALID_ARGUMENT unless `scan` is one of this laser's: its beam count and increment, no NaN
  // or negative range, intensities absent or one finite value per beam.
  Status CheckScan(const LaserScan& scan) const;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_LASER_OPTIONS_H_
