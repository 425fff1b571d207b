#ifndef RSP_CORE_SMOOTHER_POSE_GRAPH_H_
#define RSP_CORE_SMOOTHER_POSE_GRAPH_H_

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/observation/observation_model.h"

// The smoother's factor graph as plain data, and its least-squares solution with Ceres.
//   poses       x_k = (x, y, theta), one per keyframe (a scan that saw a landmark), each on its
//               robot's chain (one robot, or a team's several, interleaved in time order)
//   landmarks   l_j = (x, y)
//   odometry    r = L (pose_k in pose_p's frame - (delta + J_c (c - c0))), theta wrapped, p the
//               previous keyframe of k's robot and c that robot's calibration
//   sightings   r = L (h(x_k, l_j) + (b_r, 0) - z), bearing wrapped, under the robust loss
//   robots      r = L (h(x_k + d_k, p_m) + (b_r, 0) - z): a sighting of robot m's origin p_m
//               (x_m + d_m), d the odometry since each robot's keyframe
//   priors      on each robot's first pose (its initial covariance), c = (k_d, k_theta, b), b_r
// L is the upper Cholesky factor of a factor's information (L^T L = Sigma^-1), so every residual
// is whitened. c enters the odometry factors linearised about c0, the calibration the
// increments were integrated with (core/motion/calibration.h).
namespace rsp::core {

enum class RobustLoss { kNone, kHuber, kCauchy };

struct SmootherOptions {
  // The per-scan solve moves the newest window_poses poses and the landmarks they saw; older
  // poses are held fixed (not marginalised: their information is kept exactly, frozen).
  int window_poses = 20;
  int window_iterations = 5;
  // A free landmark's sightings from fixed poses in the window solve, newest first: they anchor
  // it to the fixed past at a cost that does not grow with the trajectory.
  int window_fixed_sightings = 20;
  // A keyframe also ends every odometry run this long without a sighting, so a blind stretch
  // is a chain of short factors: its shape is kept in the trajectory, and the calibration,
  // linearised per factor, stays accurate when the full optimization moves it far from c0.
  double keyframe_interval_s = 1.0;
  // The full optimization (every pose, landmark and the calibration) runs in the background:
  // when a landmark is seen again after loop_closure_gap_poses poses without a sighting, and
  // every full_every_poses poses. Its result is merged merge_after_poses poses after it started,
  // waiting for it if it is not done: same input, same output, whatever the machine's speed.
  int full_iterations = 30;
  int loop_closure_gap_poses = 100;
  int full_every_poses = 500;
  int merge_after_poses = 100;  // At 5 keyframes/s, 20 s for it (Victoria Park: 0.1-2 s).
  // A landmark outside the window is associated with its last marginal widened by this share of
  // the odometry's variance accumulated since it was last seen (smoother_slam.h).
  // 0 by default, chosen on Victoria Park scans 0-999: 1 let wrong matches in (19 m RMSE), 0.1
  // and 0 gave 1.96 and 1.94 m.
  double drift_scale = 0.0;
  // A merge of two landmarks (SmootherSlam::MergeLandmarks) is tried on a copy, fully
  // optimized, and taken only if it adds at most merge_max_added_chi2 to the graph's chi-square
  // (a likelihood-ratio test: 9.21 is the 99 % point for the merge's 2 degrees of freedom) and
  // the merged landmark fits the newest merge_test_sightings sightings of each twin.
  double merge_max_added_chi2 = 9.21;
  int merge_test_sightings = 10;
  RobustLoss loss = RobustLoss::kHuber;
  double loss_scale = 3.0;  // In whitened units (standard deviations).

  Status Validate() const;
};

struct GraphPose {
  double time = 0.0;
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  int robot = 0;
  int previous = -1;  // Its robot's previous keyframe; -1: the robot's first.
};

// Into pose k + 1 from its previous keyframe, k its index in PoseGraph::odometry; unused where
// pose k + 1 is a robot's first.
struct OdometryFactor {
  Eigen::Vector3d delta = Eigen::Vector3d::Zero();  // Pose k+1 in pose k's frame, at c0.
  Eigen::Matrix3d J_c = Eigen::Matrix3d::Zero();    // d delta / d c at c0.
  Eigen::Vector3d c0 = Eigen::Vector3d(1.0, 1.0, 0.0);
  Eigen::Matrix3d sqrt_information = Eigen::Matrix3d::Identity();
};

struct SightingFactor {
  int pose = 0;
  int landmark = 0;  // Slot in PoseGraph::landmarks.
  Eigen::Vector2d z = Eigen::Vector2d::Zero();
  Eigen::Matrix2d sqrt_information = Eigen::Matrix2d::Identity();
};

// A robot's sighting of another's origin, made `offset` past keyframe `pose` (the odometry run
// since, held fixed: its variance is in the factor's noise) of the other robot `offset` past
// its keyframe `observed_pose`. So a sighting adds no keyframe.
struct RobotSightingFactor {
  int pose = 0;
  int observed_pose = 0;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Vector3d observed_offset = Eigen::Vector3d::Zero();
  Eigen::Vector2d z = Eigen::Vector2d::Zero();
  Eigen::Matrix2d sqrt_information = Eigen::Matrix2d::Identity();
};

// A robot's chain: its first keyframe with its prior, and its calibration.
struct GraphRobot {
  int first_pose = 0;
  Eigen::Vector3d first_pose_prior = Eigen::Vector3d::Zero();
  Eigen::Matrix3d first_pose_sqrt_information = Eigen::Matrix3d::Zero();  // Zero: held fixed.
  Eigen::Vector3d odometry_calibration = Eigen::Vector3d(1.0, 1.0, 0.0);
  double range_bias = 0.0;
};

struct GraphLandmark {
  int64_t id = 0;
  int64_t known_id = 0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  bool removed = false;        // Its sightings stay in the graph, unused: indices never shift.
  std::vector<int> sightings;  // Indices into PoseGraph::sightings, in time order.
};

struct PoseGraph {
  std::vector<GraphPose> poses;
  std::vector<OdometryFactor> odometry;  // odometry.size() == poses.size() - 1.
  std::vector<SightingFactor> sightings;
  std::vector<std::vector<int>> sightings_of_pose;
  std::vector<GraphLandmark> landmarks;
  std::vector<RobotSightingFactor> robot_sightings;
  std::vector<GraphRobot> robots{GraphRobot()};
  // Every robot's calibration priors: standard deviations' inverses about (1, 1, 0) and 0; a
  // zero holds that part fixed.
  Eigen::Vector3d calibration_prior_weight = Eigen::Vector3d::Zero();
  double range_bias_prior_weight = 0.0;

  const GraphRobot& robot_of(int pose) const { return robots[poses[pose].robot]; }
  void AddSighting(const SightingFactor& factor);
  void Save(StateWriter* out) const;
  // Layouts before 8 (one robot) too.
  bool Load(StateReader* in);
};

// The sensor of each robot, by robot.
using GraphSensors = std::vector<std::shared_ptr<const ObservationModel>>;

// The upper Cholesky factor L of covariance^-1 (L^T L = covariance^-1).
template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::Matrix<double, N, N>& covariance);

struct SolveScope {
  int first_free_pose = 0;  // Poses before it and landmarks no free pose saw are constant.
  int max_iterations = 5;
  bool calibration_free = false;
  int fixed_sightings_per_landmark = 0;  // 0: every sighting of a free landmark.
  bool covariance = false;               // Marginals of covariance_pose and the free landmarks,
  int covariance_pose = -1;              // -1: the newest pose;
  std::vector<int> other_poses;          // and of these poses (those free), without cross terms.
};

struct SolveReport {
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  std::vector<int> free_landmarks;  // Slots, ascending.
  bool covariance_ok = false;
  Eigen::Matrix3d pose_covariance = Eigen::Matrix3d::Zero();  // Of the scope's covariance_pose.
  std::vector<Eigen::Matrix2d> landmark_covariance;           // Per free landmark.
  std::vector<Eigen::Matrix<double, 3, 2>> cross_covariance;  // That pose x landmark.
  std::vector<std::pair<int, Eigen::Matrix3d>> other_pose_covariance;  // Of the free others.
};

// A robot sighting's whitened residual r (2) at keyframes a and b and the observer's range
// bias, and its Jacobians over a, b (2 x 3 each) and the bias (2 x 1): what the solver uses
// (tests check it against central differences).
void EvaluateRobotSighting(const RobotSightingFactor& factor, const ObservationModel& sensor,
                           const Eigen::Vector3d& a, const Eigen::Vector3d& b, double range_bias,
                           Eigen::Vector2d* residual, Eigen::Matrix<double, 2, 3>* J_a,
                           Eigen::Matrix<double, 2, 3>* J_b, Eigen::Vector2d* J_bias);

// A sighting's whitened squared residual at the graph's current values (chi-square, 2 dof).
double SightingChi2(const PoseGraph& graph, const GraphSensors& sensors, int sighting);

// Minimises the graph's cost over the scope's free variables in place (single-threaded, so
// the same graph always gives the same result); thetas come back wrapped.
SolveReport SolvePoseGraph(const SolveScope& scope, const SmootherOptions& options,
                           const GraphSensors& sensors, PoseGraph* graph);

}  // namespace rsp::core

#endif  // RSP_CORE_SMOOTHER_POSE_GRAPH_H_
