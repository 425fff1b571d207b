#ifndef RSP_CORE_MOTION_MOTION_MODELS_H_
#define RSP_CORE_MOTION_MOTION_MODELS_H_

#include "core/motion/motion_model.h"

namespace rsp::core {

// The paper's unicycle model on odometry increments (Eq. 1). u = (d/dt, dtheta/dt): the
// odometric increments between two position2d poses divided by their time difference.
class OdometryModel : public MotionModel {
 public:
  Increment ToIncrement(const Eigen::Vector2d& u, double dt) const override;
  MotionStep Apply(const Pose2& pose, const Increment& increment) const override;
};

// Velocity motion model (Thrun et al., Probabilistic Robotics, 5.3): u = (v, omega) held for dt,
// integrated exactly along the arc.
class VelocityModel : public MotionModel {
 public:
  Increment ToIncrement(const Eigen::Vector2d& u, double dt) const override;
  MotionStep Apply(const Pose2& pose, const Increment& increment) const override;
};

// Ackermann (bicycle) model of the Victoria Park Ute, tracking the centre of the rear axle:
// u = (v_e, alpha), the rear-left encoder speed and the steering angle. v_e is turned into the
// axle-centre speed v_c = v_e / (1 - tan(alpha) H / L) (Guivant & Nebot; the dataset's
// SOURCE.md). The laser's offset from the axle belongs to the measurement model.
class AckermannModel : public MotionModel {
 public:
  explicit AckermannModel(const AckermannOptions& options) : options_(options) {}
  Increment ToIncrement(const Eigen::Vector2d& u, double dt) const override;
  MotionStep Apply(const Pose2& pose, const Increment& increment) const override;

 private:
  AckermannOptions options_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MOTION_MOTION_MODELS_H_
