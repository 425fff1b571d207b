#ifndef RSP_CORE_SMOOTHER_SMOOTHER_SLAM_H_
#define RSP_CORE_SMOOTHER_SMOOTHER_SLAM_H_

#include <Eigen/Core>
#include <future>
#include <memory>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/common/landmark_grid.h"
#include "core/filter/team_filter.h"
#include "core/motion/motion_model.h"
#include "core/smoother/pose_graph.h"

namespace rsp::core {

// Smoothing SLAM: the whole trajectory and map as a factor graph (core/smoother/pose_graph.h)
// behind the filters' interface, so association, map maintenance and the service are shared.
//   Keyframes   a pose at every scan that matched or added a landmark, and after every
//               options.keyframe_interval_s of odometry without one; the odometry between two
//               keyframes is integrated once (the same motion model, noise and calibration as
//               the EKF) into one relative-pose factor with its covariance and d/dc.
//   Per scan    the newest options.window_poses poses and the landmarks they saw are solved for
//               a few iterations, older poses fixed; the marginal covariances of the newest
//               pose and those landmarks come from Ceres (conditional on the fixed past).
//   Background  a full optimization (calibration included) on a copy of the graph, started by
//               a loop closure or periodically, merged a fixed number of keyframes later: poses
//               added meanwhile follow the newest optimized one rigidly.
//   Association the current pose is the newest keyframe moved by the odometry since; a landmark
//               outside the window keeps its last marginal, widened by the odometry's variance
//               accumulated since it was last seen (the drift a loop closure must absorb).
// Every change of past poses is reported as a TrajectoryRevision.
// A team (TeamFilter) is one graph: a keyframe chain per robot, interleaved in time order (the
// window is the team's newest window_poses keyframes, whichever robots made them), each robot
// with its own odometry calibration and range bias, and sightings of robots as factors between
// two robots' keyframes. A robot's chain starts at its first input.
class SmootherSlam : public TeamFilter {
 public:
  SmootherSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
               const MotionNoiseOptions& noise, const ObservationModel& sensor,
               const SmootherOptions& options, double grid_cell_m,
               const CalibrationSetup& calibration = {});
  // A team: one robot per initial pose (at least one), robot 0 selected.
  SmootherSlam(const std::vector<PoseEstimate>& robots,
               std::shared_ptr<const MotionModel> motion_model, const MotionNoiseOptions& noise,
               const ObservationModel& sensor, const SmootherOptions& options, double grid_cell_m,
               const CalibrationSetup& calibration = {});
  ~SmootherSlam() override;  // Waits for a background optimization.

  // TeamFilter.
  void SetRobotModels(int robot, std::shared_ptr<const MotionModel> motion_model,
                      const MotionNoiseOptions& noise, const ObservationModel& sensor) override;
  int AddRobot(const PoseEstimate& initial) override;
  void SelectRobot(int robot) override { active_ = robot; }
  int robot_count() const override { return static_cast<int>(robots_.size()); }
  PoseEstimate robot_pose(int robot) const override;
  // The two robots' poses taken as independent (the smoother keeps no joint marginal of them).
  LandmarkPrediction PredictRobotObservation(int other) const override;
  // A factor between the two robots' newest keyframes, the odometry since each held fixed (its
  // variance added to the noise): no keyframe. The next window solve (the team's next scan with
  // a match) takes it.
  Status ObserveRobot(int other, const RangeBearing& observation) override;

  void SetTime(double time) override;
  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override;
  // Re-points `drop`'s sightings to `keep` on a copy of the graph and optimizes it fully; taken
  // only if the merged landmark then fits the recent sightings of both (FAILED_PRECONDITION
  // otherwise, nothing changed), as if they had been associated with `keep` from the start.
  Status MergeLandmarks(int64_t keep, int64_t drop) override;
  bool merges_landmarks() const override { return true; }
  void Finish() override;

  std::vector<int64_t> LandmarksNearSensor(double radius) const override;
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override;
  LandmarkPrediction PredictObservation(int64_t landmark_id) const override;

  PoseEstimate pose() const override { return robot_pose(active_); }
  std::vector<LandmarkEstimate> landmarks() const override;
  std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const override;
  int landmark_count() const override { return static_cast<int>(slot_of_id_.size()); }
  LandmarkChanges TakeLandmarkChanges() override;
  std::optional<TrajectoryRevision> TakeTrajectoryRevision() override;
  std::optional<CalibrationEstimate> calibration() const override;
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override;
  size_t memory_bytes() const override;
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

  // The keyframe poses, oldest first (tests and diagnostics).
  const PoseGraph& graph() const { return graph_; }
  int full_optimizations() const { return full_optimizations_; }

 private:
  // What the filter knows of a landmark beyond the graph: its marginal and sightings.
  struct LandmarkState {
    Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
    Eigen::Matrix<double, 3, 2> cross = Eigen::Matrix<double, 3, 2>::Zero();
    int cross_pose = -1;  // The keyframe `cross` is with; -1: none.
    int last_pose = 0;    // Newest keyframe that saw it.
    int sightings = 0;
  };

  // A robot's models and its odometry since its newest keyframe.
  struct RobotRun {
    std::shared_ptr<const MotionModel> motion_model;
    MotionNoiseOptions noise;
    std::shared_ptr<const ObservationModel> sensor;
    PoseEstimate initial;  // Until its first keyframe.
    int keyframe = -1;     // Its newest keyframe; -1: none yet (a chain starts at its first input).
    // The odometry run since the newest keyframe, integrated in its frame.
    Pose2 run;
    Eigen::Matrix3d run_covariance = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d run_J_c = Eigen::Matrix3d::Zero();
    bool run_moved = false;
    Pose2 current;
    Eigen::Matrix3d keyframe_covariance = Eigen::Matrix3d::Zero();
    double time = 0.0;
    double elapsed = 0.0;  // Since construction, before the first SetTime.
    bool time_known = false;
    double now() const { return time_known ? time : elapsed; }  // A keyframe's time stamp.
  };

  RobotRun& active() { return robots_[active_]; }
  const RobotRun& active() const { return robots_[active_]; }
  int newest() const { return active().keyframe; }  // The selected robot's newest keyframe.
  Pose2 Keyframe(int k) const { return Pose2::FromVector(graph_.poses[k].x); }
  void AppendRobot(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                   const MotionNoiseOptions& noise, std::shared_ptr<const ObservationModel> sensor);
  void StartChain(RobotRun* robot, int r);  // Its first keyframe, where its input starts.
  void StartActive() {
    if (active().keyframe < 0) StartChain(&active(), active_);
  }
  void EnsureKeyframe();  // Ends the selected robot's odometry run with a new keyframe.
  void RefreshCurrent(RobotRun* robot);  // current from the newest keyframe and the run since.
  void RefreshAll();
  Eigen::Matrix<double, 3, 3> CurrentFromKeyframe(const RobotRun& robot) const;
  GraphSensors Sensors() const;
  void SolveWindow();
  void ReviseFrom(int first_pose);
  void LaunchFull();  // Copies the graph and starts a full optimization of the copy.
  void StartFull();   // Runs one on full_input_ in the background.
  void MergeFull();
  void AfterGlobalChange(int first_pose);
  static void RepointSightings(int from, int to, PoseGraph* graph);
  // The mean NIS per degree of freedom of the newest of `sightings`, and its 99 % bound.
  std::pair<double, double> RecentNis(const PoseGraph& graph,
                                      const std::vector<int>& sightings) const;

  SmootherOptions options_;
  CalibrationSetup calibration_;
  PoseGraph graph_;
  std::vector<LandmarkState> states_;   // By graph slot.
  std::vector<Eigen::Vector2d> drift_;  // Per keyframe: its chain's summed odometry variance.
  std::unordered_map<int64_t, int> slot_of_id_;
  std::unordered_map<int64_t, int64_t> id_of_known_id_;
  LandmarkGrid grid_;
  int64_t next_id_ = 1;
  std::vector<RobotRun> robots_;
  int active_ = 0;

  LandmarkChanges changes_;
  std::optional<int> revised_from_;  // First keyframe revised since TakeTrajectoryRevision.

  // The background optimization: its input (kept for a snapshot), the keyframe count at its
  // start, and its result.
  std::shared_ptr<const PoseGraph> full_input_;
  int full_started_at_ = 0;
  std::future<PoseGraph> full_result_;
  bool full_wanted_ = false;
  int last_full_at_ = 0;
  int full_optimizations_ = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SMOOTHER_SMOOTHER_SLAM_H_
