#ifndef RSP_CORE_MOTION_MOTION_MODEL_H_
#define RSP_CORE_MOTION_MOTION_MODEL_H_

#include <Eigen/Core>
#include <memory>
#include <string>

#include "core/common/pose2.h"
#include "core/common/status.h"

// Bayesian prediction, motion side. Every model turns its control into the step's increment
// (distance d along the heading, heading change dtheta) and then moves the pose; process noise is
// modelled on that increment, so all models share one noise description (the paper's Eq. 3).
namespace rsp::core {

// Distance travelled and heading change over one step.
struct Increment {
  double distance = 0.0;
  double dtheta = 0.0;
};

// The pose after one step with its Jacobians: J_pose (3x3) with respect to the previous pose,
// J_increment (3x2) with respect to (distance, dtheta).
struct MotionStep {
  Pose2 pose;
  Eigen::Matrix3d J_pose = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 3, 2> J_increment = Eigen::Matrix<double, 3, 2>::Zero();
};

class MotionModel {
 public:
  virtual ~MotionModel() = default;

  // The increment of control u held for dt seconds (u is model specific, see each model).
  virtual Increment ToIncrement(const Eigen::Vector2d& u, double dt) const = 0;

  // Moves `pose` by `increment`.
  virtual MotionStep Apply(const Pose2& pose, const Increment& increment) const = 0;
};

// Process noise on the increment, with variances that grow with distance and rotation (so the
// noise of a path does not depend on the odometry rate) plus a floor per second. The paper's
// Eq. 3 scales a diagonal process noise by the tuning factor kappa; so does this one.
struct MotionNoiseOptions {
  double kappa = 1.0;
  double distance_var_per_m = 1e-4;  // m^2 per metre travelled.
  double dtheta_var_per_rad = 1e-3;  // rad^2 per radian turned.
  double dtheta_var_per_m = 2e-4;    // rad^2 per metre travelled.
  double position_var_per_s = 1e-8;  // m^2 per second, even at rest.
  double heading_var_per_s = 1e-8;   // rad^2 per second, even at rest.

  Status Validate() const;
};

// Q (3x3, symmetric positive semi-definite) for one step: kappa * (J_inc M J_inc^T + floor * dt).
Eigen::Matrix3d ProcessNoise(const MotionStep& step, const Increment& increment, double dt,
                             const MotionNoiseOptions& noise);

// Covariance M (2x2, diagonal) of one step's increment, before kappa.
Eigen::Matrix2d IncrementCovariance(const Increment& increment, const MotionNoiseOptions& noise);

// The paper's Eq. 1: x += d cos(theta), y += d sin(theta), theta += dtheta (Euler step).
MotionStep ApplyEuler(const Pose2& pose, const Increment& increment);

// Exact integration along a circular arc of length d turning by dtheta.
MotionStep ApplyArc(const Pose2& pose, const Increment& increment);

enum class MotionModelType { kOdometry, kVelocity, kAckermann };

struct AckermannOptions {
  double wheelbase_m = 2.83;               // Victoria Park's Ute: rear to front axle.
  double encoder_lateral_offset_m = 0.76;  // Rear-left wheel encoder from the centre line.

  Status Validate() const;
};

struct MotionModelOptions {
  MotionModelType type = MotionModelType::kOdometry;
  AckermannOptions ackermann;
  MotionNoiseOptions noise;

  Status Validate() const;
};

std::unique_ptr<MotionModel> MakeMotionModel(const MotionModelOptions& options);

}  // namespace rsp::core

#endif  // RSP_CORE_MOTION_MOTION_MODEL_H_
