#ifndef RSP_CORE_OBSERVATION_OBSERVATION_MODEL_H_
#define RSP_CORE_OBSERVATION_OBSERVATION_MODEL_H_

#include <Eigen/Core>
#include <memory>

#include "core/common/pose2.h"

namespace rsp::core {

// The measurement model every filter and map maintenance use: what a point landmark at l_world
// looks like, as a 2-vector z, from a robot at world_T_robot, and back. The paper's range and
// bearing (RangeBearingModel) is the one implementation today; another sensor (a camera's
// bearing and elevation-derived range, say) is another subclass, nothing in the filters changes.
class ObservationModel {
 public:
  virtual ~ObservationModel() = default;

  virtual std::unique_ptr<ObservationModel> Clone() const = 0;

  // z = h(world_T_robot, l_world), with Jacobians J_z_robot (2x3) and J_z_landmark (2x2);
  // either may be null.
  virtual Eigen::Vector2d Predict(const Pose2& world_T_robot, const Eigen::Vector2d& l_world,
                                  Eigen::Matrix<double, 2, 3>* J_z_robot,
                                  Eigen::Matrix2d* J_z_landmark) const = 0;

  // l = h^-1(world_T_robot, z) for landmark initialisation, with Jacobians J_l_robot (2x3) and
  // J_l_z (2x2); either may be null.
  virtual Eigen::Vector2d Invert(const Pose2& world_T_robot, const Eigen::Vector2d& z,
                                 Eigen::Matrix<double, 2, 3>* J_l_robot,
                                 Eigen::Matrix2d* J_l_z) const = 0;

  // Where the sensor sits on the robot: near-sensor queries start here.
  virtual const Pose2& robot_T_sensor() const = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_OBSERVATION_OBSERVATION_MODEL_H_
