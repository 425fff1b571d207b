#include "core/observation/range_bearing_model.h"

#include <cmath>

namespace rsp::core {
namespace {

// Sensor position in the world and its derivative with respect to the robot heading.
void SensorPosition(const Pose2& world_T_robot, const Pose2& robot_T_sensor, Eigen::Vector2d* s,
                    Eigen::Vector2d* ds_dtheta) {
  const double c = std::cos(world_T_robot.theta), sn = std::sin(world_T_robot.theta);
  const double mx = robot_T_sensor.x, my = robot_T_sensor.y;
  *s = {world_T_robot.x + c * mx - sn * my, world_T_robot.y + sn * mx + c * my};
  *ds_dtheta = {-sn * mx - c * my, c * mx - sn * my};
}

}  // namespace

Eigen::Vector2d RangeBearingModel::Predict(const Pose2& world_T_robot,
                                           const Eigen::Vector2d& l_world,
                                           Eigen::Matrix<double, 2, 3>* J_z_robot,
                                           Eigen::Matrix2d* J_z_landmark) const {
  Eigen::Vector2d s, ds_dtheta;
  SensorPosition(world_T_robot, robot_T_sensor_, &s, &ds_dtheta);
  const Eigen::Vector2d delta = l_world - s;
  const double q = std::max(delta.squaredNorm(), 1e-12);
  const double range = std::sqrt(q);
  const Eigen::Vector2d z(range, WrapAngle(std::atan2(delta.y(), delta.x()) - world_T_robot.theta -
                                           robot_T_sensor_.theta));
  if (J_z_landmark) {
    *J_z_landmark << delta.x() / range, delta.y() / range, -delta.y() / q, delta.x() / q;
  }
  if (J_z_robot) {
    // d(delta)/d(x, y) = -I, d(delta)/d(theta) = -ds_dtheta.
    (*J_z_robot)(0, 0) = -delta.x() / range;
    (*J_z_robot)(0, 1) = -delta.y() / range;
    (*J_z_robot)(0, 2) = -delta.dot(ds_dtheta) / range;
    (*J_z_robot)(1, 0) = delta.y() / q;
    (*J_z_robot)(1, 1) = -delta.x() / q;
    (*J_z_robot)(1, 2) = (delta.y() * ds_dtheta.x() - delta.x() * ds_dtheta.y()) / q - 1.0;
  }
  return z;
}

Eigen::Vector2d RangeBearingModel::Invert(const Pose2& world_T_robot, const Eigen::Vector2d& z,
                                          Eigen::Matrix<double, 2, 3>* J_l_robot,
                                          Eigen::Matrix2d* J_l_z) const {
  Eigen::Vector2d s, ds_dtheta;
  SensorPosition(world_T_robot, robot_T_sensor_, &s, &ds_dtheta);
  const double angle = world_T_robot.theta + robot_T_sensor_.theta + z.y();
  const double c = std::cos(angle), sn = std::sin(angle);
  if (J_l_robot) {
    *J_l_robot << 1.0, 0.0, ds_dtheta.x() - z.x() * sn, 0.0, 1.0, ds_dtheta.y() + z.x() * c;
  }
  if (J_l_z) *J_l_z << c, -z.x() * sn, sn, z.x() * c;
  return s + z.x() * Eigen::Vector2d(c, sn);
}

}  // namespace rsp::core
