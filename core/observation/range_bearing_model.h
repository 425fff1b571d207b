#ifndef RSP_CORE_OBSERVATION_RANGE_BEARING_MODEL_H_
#define RSP_CORE_OBSERVATION_RANGE_BEARING_MODEL_H_

#include <Eigen/Core>

#include "core/common/pose2.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// The paper's measurement model (Eq. 2), generalised to a sensor mounted at robot_T_sensor:
// z = (|l - s|, atan2(l_y - s_y, l_x - s_x) - theta - theta_mount), s the sensor position in the
// world. With the Ackermann model this is ACFR's laser offset (a, b) = (3.78, 0.5) m.
class RangeBearingModel final : public ObservationModel {
 public:
  explicit RangeBearingModel(const Pose2& robot_T_sensor = {}) : robot_T_sensor_(robot_T_sensor) {}

  std::unique_ptr<ObservationModel> Clone() const override {
    return std::make_unique<RangeBearingModel>(*this);
  }

  // Predicted (range, bearing) of landmark l_world from world_T_robot, with Jacobians J_z_robot
  // (2x3) and J_z_landmark (2x2); either may be null.
  Eigen::Vector2d Predict(const Pose2& world_T_robot, const Eigen::Vector2d& l_world,
                          Eigen::Matrix<double, 2, 3>* J_z_robot,
                          Eigen::Matrix2d* J_z_landmark) const override;

  // Inverse model for landmark initialisation: the landmark position given the robot pose and a
  // (range, bearing) measurement, with Jacobians J_l_robot (2x3) and J_l_z (2x2).
  Eigen::Vector2d Invert(const Pose2& world_T_robot, const Eigen::Vector2d& z,
                         Eigen::Matrix<double, 2, 3>* J_l_robot,
                         Eigen::Matrix2d* J_l_z) const override;

  const Pose2& robot_T_sensor() const override { return robot_T_sensor_; }

 private:
  Pose2 robot_T_sensor_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_OBSERVATION_RANGE_BEARING_MODEL_H_
