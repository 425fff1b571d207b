#ifndef RSP_CORE_SENSOR_MEASUREMENTS_H_
#define RSP_CORE_SENSOR_MEASUREMENTS_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/common/pose2.h"

// The plain measurement structs that flow into the pipeline. Times are the robot's clock, seconds.
namespace rsp::core {

// A raw 2-D laser scan in the sensor frame (Player laser / ROS LaserScan style): beam i points at
// angle_min + i * angle_increment. A range of +inf (or >= the sensor's max range) means no return;
// NaN is malformed input.
struct LaserScan {
  double time = 0.0;
  double angle_min = 0.0;
  double angle_increment = 0.0;
  std::vector<double> ranges;
  std::vector<double> intensities;  // Per beam, as the sensor reports them; empty: none.
};

// An odometric pose as reported by Player's position2d: the robot's dead-reckoned pose.
struct OdometryPose {
  double time = 0.0;
  Pose2 pose;
};

// A control held from `time` until the next one: (v, omega) for the velocity model,
// (speed, steering angle) for the Ackermann model.
struct ControlInput {
  double time = 0.0;
  Eigen::Vector2d u = Eigen::Vector2d::Zero();
};

constexpr int64_t kNoKnownId = -1;

// A landmark seen by the sensor: range and bearing of its centre in the sensor frame, its
// diameter (0 when unknown), the measurement covariance over (range, bearing), and an identity
// where the dataset provides one (kNoKnownId otherwise).
struct RangeBearing {
  double range = 0.0;
  double bearing = 0.0;
  double diameter = 0.0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
  int64_t known_id = kNoKnownId;
};

// The source has no more data (SlamPipeline::Finish).
struct EndOfInput {
  double time = 0.0;
};

// All landmarks extracted from one scan (or given pre-extracted), stamped with the scan's time.
struct ObservationSet {
  double time = 0.0;
  std::vector<RangeBearing> observations;
  int fused_detections = 0;  // Detections of one object by several extractors, fused into one.
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_MEASUREMENTS_H_
