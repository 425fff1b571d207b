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
#include "core/filter/slam_filter.h"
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
class SmootherSlam : public SlamFilter {
 public:
  SmootherSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
               const MotionNoiseOptions& noise, const ObservationModel& sensor,
               const SmootherOptions& options, double grid_cell_m,
               const CalibrationSetup& calibration = {});
  ~SmootherSlam() override;  // Waits for a background optimization.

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

  PoseEstimate pose() const override;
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

  int newest() const { return static_cast<int>(graph_.poses.size()) - 1; }
  double now() const { return time_known_ ? time_ : elapsed_; }  // A keyframe's time stamp.
  Pose2 Keyframe(int k) const { return Pose2::FromVector(graph_.poses[k].x); }
  void EnsureKeyframe();  // Ends the odometry run since the newest keyframe with a new one.
  void RefreshCurrent();  // current_ from the newest keyframe and the run since it.
  Eigen::Matrix<double, 3, 3> CurrentFromKeyframe() const;  // d current / d keyframe.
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

  std::shared_ptr<const MotionModel> motion_model_;
  MotionNoiseOptions noise_;
  std::shared_ptr<const ObservationModel> sensor_;
  SmootherOptions options_;
  CalibrationSetup calibration_;
  PoseGraph graph_;
  std::vector<LandmarkState> states_;   // By graph slot.
  std::vector<Eigen::Vector2d> drift_;  // Per keyframe: summed odometry variance (xy, theta).
  std::unordered_map<int64_t, int> slot_of_id_;
  std::unordered_map<int64_t, int64_t> id_of_known_id_;
  LandmarkGrid grid_;
  int64_t next_id_ = 1;

  // The odometry run since the newest keyframe, integrated in its frame.
  Pose2 run_;
  Eigen::Matrix3d run_covariance_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d run_J_c_ = Eigen::Matrix3d::Zero();
  bool run_moved_ = false;
  Pose2 current_;
  Eigen::Matrix3d keyframe_covariance_ = Eigen::Matrix3d::Zero();
  double time_ = 0.0;
  double elapsed_ = 0.0;  // Since construction, before the first SetTime.
  bool time_known_ = false;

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
