#ifndef RSP_CORE_MOTION_CALIBRATION_H_
#define RSP_CORE_MOTION_CALIBRATION_H_

#include <Eigen/Core>

#include "core/common/status.h"
#include "core/motion/motion_model.h"

// Online calibration: the filters carry the odometry model's systematic errors (and the range
// sensor's offset) as state, with a prior and a slow random walk, instead of a constant fitted
// to one dataset's ground truth. A measured increment (d, dtheta) over dt seconds becomes
//   d'      = k_d d
//   dtheta' = k_theta dtheta + b u,   u = dt (velocity model: b is a turn-rate bias, rad/s)
//                                     u = d  (odometry and Ackermann: b is a turn per metre;
//                                             a steering offset delta gives b = delta / L)
// and a range reading r of a landmark at true range rho is r = rho + b_r.
// c = (k_d, k_theta, b) starts at (1, 1, 0); b_r at 0.
namespace rsp::core {

struct Calibration {
  double distance_scale = 1.0;  // k_d
  double turn_scale = 1.0;      // k_theta
  double turn_bias = 0.0;       // b: rad/s or rad/m, see TurnBiasPerSecond
  double range_bias = 0.0;      // b_r, metres

  Eigen::Vector3d odometry() const { return {distance_scale, turn_scale, turn_bias}; }
  void set_odometry(const Eigen::Vector3d& c) {
    distance_scale = c(0);
    turn_scale = c(1);
    turn_bias = c(2);
  }
};

// A filter's calibration estimate: the mean, and the standard deviations of (k_d, k_theta, b,
// b_r) (zero for what is not estimated).
struct CalibrationEstimate {
  Calibration mean;
  Eigen::Vector4d sigma = Eigen::Vector4d::Zero();
};

// The priors and random walks; disabled parts stay exactly at their nominal values.
struct CalibrationOptions {
  bool odometry = false;               // Estimate (k_d, k_theta, b).
  double distance_scale_sigma = 0.05;  // Prior standard deviation of k_d about 1.
  double turn_scale_sigma = 0.2;       // Of k_theta about 1.
  double turn_bias_sigma = 0.02;       // Of b about 0 (rad/s or rad/m).
  double scale_var_per_s = 1e-7;       // Random walk of k_d and k_theta, per second.
  double turn_bias_var_per_s = 1e-8;   // Random walk of b, per second.
  bool range_bias = false;             // Estimate b_r (EKF; the particle filters ignore it).
  double range_bias_sigma = 0.1;       // Prior standard deviation of b_r about 0, metres.
  double range_bias_var_per_s = 0.0;   // Random walk of b_r, per second.

  bool any() const { return odometry || range_bias; }
  Status Validate() const;
};

// What a filter calibrates: the options and the motion model's turn-bias unit.
struct CalibrationSetup {
  CalibrationOptions options;
  bool turn_bias_per_second = true;
};

// Whether model `type`'s turn bias is per second (velocity) or per metre (odometry, Ackermann).
bool TurnBiasPerSecond(MotionModelType type);

// The calibrated increment, and its Jacobian (2x3) with respect to c = (k_d, k_theta, b).
Increment Calibrate(const Increment& increment, double dt, const Calibration& calibration,
                    bool bias_per_second, Eigen::Matrix<double, 2, 3>* J_c = nullptr);

// The prior covariance of c (3x3, diagonal; zero when odometry calibration is off).
Eigen::Matrix3d OdometryCalibrationPrior(const CalibrationOptions& options);

// The random walk of c over dt seconds (3x3, diagonal; zero when off).
Eigen::Matrix3d OdometryCalibrationWalk(const CalibrationOptions& options, double dt);

}  // namespace rsp::core

#endif  // RSP_CORE_MOTION_CALIBRATION_H_
