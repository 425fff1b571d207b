#ifndef RSP_CORE_FILTER_TEAM_FILTER_H_
#define RSP_CORE_FILTER_TEAM_FILTER_H_

#include <memory>

#include "core/filter/slam_filter.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// A filter several robots share (one map, a pose per robot): the single-robot operations of
// SlamFilter act on the selected robot. The EKF (a robot block per robot) and the smoother (a
// keyframe chain per robot) are team filters.
class TeamFilter : public SlamFilter {
 public:
  // Robot `robot`'s own motion model, noise and sensor mounting (by default, the filter's).
  virtual void SetRobotModels(int robot, std::shared_ptr<const MotionModel> motion_model,
                              const MotionNoiseOptions& noise, const ObservationModel& sensor) = 0;
  // A robot joining the team with robot 0's models, uncorrelated with the state; its id, the
  // old robot_count(). The selected robot stays selected.
  virtual int AddRobot(const PoseEstimate& initial) = 0;
  // The robot the single-robot operations act on from now on, 0 .. robot_count() - 1.
  virtual void SelectRobot(int robot) = 0;
  virtual PoseEstimate robot_pose(int robot) const = 0;
  // The selected robot's predicted sighting of robot `other`'s origin (its marker), with the
  // innovation covariance less the measurement noise, for a gate.
  virtual LandmarkPrediction PredictRobotObservation(int other) const = 0;
  // The selected robot's sighting of robot `other`: a measurement between the two poses.
  // INVALID_ARGUMENT for itself or an unknown robot.
  virtual Status ObserveRobot(int other, const RangeBearing& observation) = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_TEAM_FILTER_H_
