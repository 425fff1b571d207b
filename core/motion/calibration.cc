#include "core/motion/calibration.h"

#include "core/common/validate.h"

namespace rsp::core {

Status CalibrationOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckNonNegative(distance_scale_sigma, "calibration.distance_scale_sigma"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(turn_scale_sigma, "calibration.turn_scale_sigma"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(turn_bias_sigma, "calibration.turn_bias_sigma"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(scale_var_per_s, "calibration.scale_var_per_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(turn_bias_var_per_s, "calibration.turn_bias_var_per_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(range_bias_sigma, "calibration.range_bias_sigma"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(range_bias_var_per_s, "calibration.range_bias_var_per_s"));
  return Status::Ok();
}

bool TurnBiasPerSecond(MotionModelType type) { return type == MotionModelType::kVelocity; }

Increment Calibrate(const Increment& increment, double dt, const Calibration& calibration,
                    bool bias_per_second, Eigen::Matrix<double, 2, 3>* J_c) {
  const double u = bias_per_second ? dt : increment.distance;
  if (J_c) *J_c << increment.distance, 0.0, 0.0, 0.0, increment.dtheta, u;
  return {calibration.distance_scale * increment.distance,
          calibration.turn_scale * increment.dtheta + calibration.turn_bias * u};
}

Eigen::Matrix3d OdometryCalibrationPrior(const CalibrationOptions& options) {
  if (!options.odometry) return Eigen::Matrix3d::Zero();
  return Eigen::Vector3d(options.distance_scale_sigma * options.distance_scale_sigma,
                         options.turn_scale_sigma * options.turn_scale_sigma,
                         options.turn_bias_sigma * options.turn_bias_sigma)
      .asDiagonal();
}

Eigen::Matrix3d OdometryCalibrationWalk(const CalibrationOptions& options, double dt) {
  if (!options.odometry) return Eigen::Matrix3d::Zero();
  return (dt * Eigen::Vector3d(options.scale_var_per_s, options.scale_var_per_s,
                               options.turn_bias_var_per_s))
      .asDiagonal();
}

}  // namespace rsp::core
