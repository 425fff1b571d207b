#include "core/motion/motion_models.h"

#include <cmath>

#include "core/common/validate.h"

namespace rsp::core {

Status MotionNoiseOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(kappa, "motion.noise.kappa"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(distance_var_per_m, "motion.noise.distance_var_per_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(dtheta_var_per_rad, "motion.noise.dtheta_var_per_rad"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(dtheta_var_per_m, "motion.noise.dtheta_var_per_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(position_var_per_s, "motion.noise.position_var_per_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(heading_var_per_s, "motion.noise.heading_var_per_s"));
  return Status::Ok();
}

Status AckermannOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(wheelbase_m, "motion.ackermann.wheelbase_m"));
  RSP_RETURN_IF_ERROR(
      CheckFinite(encoder_lateral_offset_m, "motion.ackermann.encoder_lateral_offset_m"));
  return Status::Ok();
}

Status MotionModelOptions::Validate() const {
  RSP_RETURN_IF_ERROR(noise.Validate());
  if (type == MotionModelType::kAckermann) RSP_RETURN_IF_ERROR(ackermann.Validate());
  return Status::Ok();
}

std::unique_ptr<MotionModel> MakeMotionModel(const MotionModelOptions& options) {
  switch (options.type) {
    case MotionModelType::kOdometry:
      return std::make_unique<OdometryModel>();
    case MotionModelType::kVelocity:
      return std::make_unique<VelocityModel>();
    case MotionModelType::kAckermann:
      return std::make_unique<AckermannModel>(options.ackermann);
  }
  return nullptr;
}

Eigen::Matrix2d IncrementCovariance(const Increment& increment, const MotionNoiseOptions& noise) {
  const double distance = std::abs(increment.distance);
  const double turn = std::abs(increment.dtheta);
  Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
  M(0, 0) = noise.distance_var_per_m * distance;
  M(1, 1) = noise.dtheta_var_per_rad * turn + noise.dtheta_var_per_m * distance;
  return M;
}

Eigen::Matrix3d ProcessNoise(const MotionStep& step, const Increment& increment, double dt,
                             const MotionNoiseOptions& noise) {
  Eigen::Matrix3d Q =
      step.J_increment * IncrementCovariance(increment, noise) * step.J_increment.transpose();
  Q(0, 0) += noise.position_var_per_s * dt;
  Q(1, 1) += noise.position_var_per_s * dt;
  Q(2, 2) += noise.heading_var_per_s * dt;
  return noise.kappa * Q;
}

MotionStep ApplyEuler(const Pose2& pose, const Increment& increment) {
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  const double d = increment.distance;
  MotionStep step;
  step.pose = {pose.x + d * c, pose.y + d * s, WrapAngle(pose.theta + increment.dtheta)};
  step.J_pose(0, 2) = -d * s;
  step.J_pose(1, 2) = d * c;
  step.J_increment << c, 0.0, s, 0.0, 0.0, 1.0;
  return step;
}

MotionStep ApplyArc(const Pose2& pose, const Increment& increment) {
  const double d = increment.distance, w = increment.dtheta;
  if (std::abs(w) < 1e-6) {
    // Second-order expansion about a straight line keeps the Jacobian smooth through w = 0.
    const double mid = pose.theta + 0.5 * w;
    const double c = std::cos(mid), s = std::sin(mid);
    MotionStep step;
    step.pose = {pose.x + d * c, pose.y + d * s, WrapAngle(pose.theta + w)};
    step.J_pose(0, 2) = -d * s;
    step.J_pose(1, 2) = d * c;
    step.J_increment << c, -0.5 * d * s, s, 0.5 * d * c, 0.0, 1.0;
    return step;
  }
  const double theta1 = pose.theta + w;
  const double s0 = std::sin(pose.theta), c0 = std::cos(pose.theta);
  const double s1 = std::sin(theta1), c1 = std::cos(theta1);
  const double radius = d / w;
  MotionStep step;
  step.pose = {pose.x + radius * (s1 - s0), pose.y - radius * (c1 - c0), WrapAngle(theta1)};
  step.J_pose(0, 2) = radius * (c1 - c0);
  step.J_pose(1, 2) = radius * (s1 - s0);
  // d/dd of radius = 1/w; d/dw of radius * f(theta0 + w) = -d/w^2 f + radius f'.
  step.J_increment(0, 0) = (s1 - s0) / w;
  step.J_increment(1, 0) = -(c1 - c0) / w;
  step.J_increment(0, 1) = -d / (w * w) * (s1 - s0) + radius * c1;
  step.J_increment(1, 1) = d / (w * w) * (c1 - c0) + radius * s1;
  step.J_increment(2, 1) = 1.0;
  return step;
}

Increment OdometryModel::ToIncrement(const Eigen::Vector2d& u, double dt) const {
  return {u.x() * dt, u.y() * dt};
}

MotionStep OdometryModel::Apply(const Pose2& pose, const Increment& increment) const {
  return ApplyEuler(pose, increment);
}

Increment VelocityModel::ToIncrement(const Eigen::Vector2d& u, double dt) const {
  return {u.x() * dt, u.y() * dt};
}

MotionStep VelocityModel::Apply(const Pose2& pose, const Increment& increment) const {
  return ApplyArc(pose, increment);
}

Increment AckermannModel::ToIncrement(const Eigen::Vector2d& u, double dt) const {
  const double tan_steering = std::tan(u.y());
  const double axle_speed =
      u.x() / (1.0 - tan_steering * options_.encoder_lateral_offset_m / options_.wheelbase_m);
  const double distance = axle_speed * dt;
  return {distance, distance * tan_steering / options_.wheelbase_m};
}

MotionStep AckermannModel::Apply(const Pose2& pose, const Increment& increment) const {
  // The ACFR discrete model is an Euler step of the axle centre.
  return ApplyEuler(pose, increment);
}

}  // namespace rsp::core
