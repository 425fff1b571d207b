#ifndef RSP_CORE_PIPELINE_TEAM_PIPELINE_H_
#define RSP_CORE_PIPELINE_TEAM_PIPELINE_H_

#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/filter/ekf_slam.h"
#include "core/filter/random.h"
#include "core/filter/team_filter.h"
#include "core/pipeline/pipeline_options.h"
#include "core/pipeline/slam_pipeline.h"

namespace rsp::core {

// A sighting of one team robot by another's sensor: range and bearing to the observed robot's
// origin (where its marker sits), in the observer's sensor frame.
struct RobotSighting {
  double time = 0.0;
  int observer = 0;
  int observed = 0;
  double range = 0.0;
  double bearing = 0.0;
};

struct TeamOptions {
  // The noise of sightings of robots; unset: each observer's landmark sightings'
  // (observation_noise on its laser).
  std::optional<ObservationNoiseOptions> sighting_noise;
  // Each robot's own options (its laser and mounting, observation and motion noise, extraction,
  // association, maintenance), one per robot; empty: every robot has the team's. The EKF,
  // calibration and consistency options and the motion model type are the team's.
  std::vector<PipelineOptions> robot_options;
  // A pair's sighting is used only once the two robots have moved apart or turned this much
  // (metres, and radians times this) since its last used one: sightings from one relative pose
  // share their errors (the marker's offset, the camera's bias), so they are not independent
  // evidence. 0: every sighting is used. Skipped ones are counted.
  double min_relative_motion_m = 0.0;
  // A sighting is used only while both robots' heading sigmas are below this (rad): an EKF
  // linearised at a heading that far off turns a position correction into a wrong heading (a
  // robot standing still gains heading variance from its turn-bias calibration). 0: no bound.
  double max_heading_sigma_rad = 0.0;
  // Robots whose start is unknown (robot 0's never is: its start is the team's frame). Each maps
  // alone, in a frame of its own starting at its given initial pose, until its map is found in
  // the team's; then it is merged (TeamMerge).
  std::vector<int> unknown_starts;
  // A merge needs this many of the robot's landmarks found in the team's map, spread at least
  // merge_min_spread_m (what fixes the rotation), each within the association gate of its
  // match after the fit.
  int merge_min_landmarks = 4;
  double merge_min_spread_m = 1.0;
  // Without identities (constellations): the best transform must hold this many more landmarks
  // than any distinct one, and twice as many (a symmetric layout, or one a partial map fits two
  // ways, is refused).
  int merge_margin_landmarks = 2;
  // The prior sigma of the frames' transform when a map joins: wide against the fit's own error
  // (centimetres), so the fused landmarks decide it.
  double merge_prior_sigma_m = 1.0;
  double merge_prior_sigma_rad = 0.2;
  // true: the robot's own map joins the team's, its landmarks fused (EkfSlam::JoinRobotMap);
  // false: only the robot joins, at the pose its landmarks give (a fit weighted by each
  // landmark's covariance relative to the robot), and its own map is left (what it maps again
  // goes into the team's). On MRCLAM the own maps after 40-90 s alone are metres off, and
  // fusing them pulled the team's map (docs/results.md).
  bool merge_own_map = false;
  // Sightings between an unmerged robot and a merged one link the two frames: each puts one
  // robot's position in both (the sighting placed from the observer's pose in its frame, the
  // seen robot's own pose in the other). Once this many links of the last merge_link_window_s,
  // spread merge_min_spread_m in both frames, fit one rigid transform with every residual within
  // three sigmas of their noise (the sighting's, the merged robot's, the unmerged robot's drift
  // since), the robot joins where they put it. 0: no merge by sightings. Chosen on MRCLAM D1: off
  // (merges by 10 links over 3-25 s put the merged robot 0.2-1.0 m and 4-17 deg off, and every
  // robot's ATE went from 0.35-0.43 to 0.95-1.48 m); a robot without landmarks of its own (a blind
  // one) can merge no other way (TeamPipelineTest).
  int merge_min_links = 0;
  double merge_link_window_s = 30.0;
  // A robot joins only once the fit fixes its pose this well (sigmas, m and rad). Chosen on
  // MRCLAM Dataset 1 (0.15 m / 0.026 rad, three sigmas inside the 0.5 m and 5 deg that make a
  // merge wrong, waited 176 s; no bound merged wrongly): docs/results.md.
  double merge_max_sigma_m = 0.3;
  double merge_max_sigma_rad = 0.05;
  // The robots the team may grow to by AddRobot, at least those it is created with and at most
  // TeamPipeline::kMaxRobots; 0: those it is created with (no robot joins).
  int max_robots = 0;
};

// A team as a session is created with: each robot's start (robot r is starts[r]) and the
// team's options.
struct TeamSetup {
  std::vector<PoseEstimate> starts;
  TeamOptions options;
};

struct TeamCounts {
  int64_t robot_sightings = 0;  // Given.
  int64_t applied = 0;
  int64_t rejected_by_gate = 0;  // Innovation past association.gate_chi2: a wrong reading.
  int64_t out_of_time = 0;       // A robot's estimate stood too far from the sighting's time.
  int64_t repeated = 0;  // From nearly the same relative pose as the pair's last (TeamOptions).
  int64_t uncertain_heading = 0;     // A robot's heading sigma was above max_heading_sigma_rad.
  int64_t unmerged = 0;              // Between two robots both still in frames of their own.
  int64_t merge_searches = 0;        // Unmerged robots' scans searched for their map in the team's.
  int64_t merges_refused = 0;        // Found, but ambiguous or failing the gate.
  int64_t merges_too_uncertain = 0;  // The fit left the pose less certain than merge_max_sigma.
  int64_t frame_links = 0;  // Sightings between an unmerged and a merged robot, kept as links.
};

// A robot whose start was unknown, merged into the team's frame.
struct TeamMerge {
  int robot = 0;
  double time = 0.0;            // The robot's time when it merged.
  std::string evidence;         // In words: what matched.
  Pose2 team_T_own;             // Its own frame in the team's (before the fusion refined it).
  Pose2 pose;                   // Its pose in the team's frame then.
  int landmarks = 0;            // Of its map, found in the team's.
  double rms_residual_m = 0.0;  // Of the fit.
  int landmarks_left = 0;       // Of its own map, not carried over (merge_own_map false).
  // The sigmas of `pose` right after the merge: position (the larger axis) and heading.
  double sigma_m = 0.0;
  double sigma_rad = 0.0;
};

// Several robots building one map (issue 34): one SlamPipeline per robot, with its own clock,
// motion input, association, map maintenance and health, each estimating through its
// TeamMember view of one shared EKF (robot blocks r_0 .. r_{R-1}, then the landmarks). Robots'
// clocks share one time base and are fed in time order; sightings of one robot by another
// join their blocks. A robot with an unknown start maps alone until its map is found in the
// team's (by landmark identities where both have them, else by constellation), then its map is
// joined and the shared landmarks fused (EkfSlam::JoinRobotMap, MergeLandmarks).
// The EKF or the smoother (known starts only: merges need the EKF), mapping. Not thread-safe: one
// owner (the views select robots in the shared filter, even from const queries).
class TeamPipeline {
 public:
  // A sighting is applied only when both robots' estimates stand within this of its time (the
  // EKF keeps each robot's latest pose, not its past ones).
  static constexpr double kMaxSightingSkewS = 0.05;
  static constexpr int kMaxRobots = 64;
  static constexpr int kMaxMergeLinks = 10000;  // Links kept per unmerged robot, at most.

  // INVALID_ARGUMENT for invalid options, an algorithm other than the EKF, no robot or an
  // invalid initial pose (naming the robot), or robot 0 or an unknown robot among the unknown
  // starts.
  static Status Create(const PipelineOptions& options, const std::vector<PoseEstimate>& robots,
                       std::unique_ptr<TeamPipeline>* team, const TeamOptions& team_options = {});

  int robot_count() const { return static_cast<int>(robots_.size()); }
  const PipelineOptions& options() const { return options_; }  // The team's.
  const SlamPipeline& robot(int r) const { return *robots_[r]; }

  // A robot's input, as SlamPipeline's (INVALID_ARGUMENT for an unknown robot); an unmerged
  // robot's scan is then searched for a merge.
  Status AddOdometry(int r, const OdometryPose& odometry);
  Status AddControl(int r, const ControlInput& control);
  Status AddScan(int r, const LaserScan& scan);
  Status AddObservations(int r, const ObservationSet& observations);

  // A robot joining the running team with the team's options: known start (its pose in the
  // team's frame), or unknown (it maps alone from `start` until merged); its id, the old
  // robot_count(), in *robot. As if it had been named at creation and sent nothing so far.
  // INVALID_ARGUMENT for an invalid start; RESOURCE_EXHAUSTED past TeamOptions::max_robots.
  Status AddRobot(const PoseEstimate& start, bool unknown_start, int* robot);

  // INVALID_ARGUMENT for an unknown robot, a robot sighting itself or a non-finite or
  // non-positive range; FAILED_PRECONDITION when a robot is not merged yet, a robot's estimate
  // stands more than kMaxSightingSkewS from the sighting's time, or the innovation fails the
  // gate (counted; nothing changes). Its noise is TeamOptions::sighting_noise.
  Status AddRobotSighting(const RobotSighting& sighting);

  // Every robot's input has ended; robot r's has (INVALID_ARGUMENT for an unknown robot). Each
  // runs the smoother's full optimization.
  void Finish();
  Status Finish(int r);

  // The whole team (the shared EKF, each robot's pipeline or own EKF, merges, links, counts) as
  // bytes, and back into a team created with the same options, robots and team options: after
  // it both go on bit for bit alike. After a failed load, discard the team.
  bool SaveState(StateWriter* out) const;
  Status LoadState(StateReader* in);

  // Readers take r in 0 .. robot_count() - 1.
  // A robot's pose: in the team's frame once merged (merged(r)), in its own before.
  PoseEstimate pose(int r) const { return robots_[r]->pose(); }
  bool merged(int r) const { return merged_[r]; }
  const std::vector<TeamMerge>& merges() const { return merges_; }
  const std::string& last_merge_refusal() const { return last_refusal_; }
  std::vector<LandmarkEstimate> landmarks() const { return shared_->landmarks(); }
  std::optional<LandmarkEstimate> landmark(int64_t id) const { return shared_->landmark(id); }
  // The team map's landmarks changed since the last call (SlamFilter::TakeLandmarkChanges).
  LandmarkChanges TakeLandmarkChanges() { return shared_->TakeLandmarkChanges(); }
  const TeamFilter& filter() const { return *shared_; }
  const EkfSlam* ekf() const { return ekf_; }  // The team's EKF; null for the smoother.
  // The team's past poses revised since the last call (the smoother's; SlamFilter's).
  std::optional<TrajectoryRevision> TakeTrajectoryRevision() {
    return shared_->TakeTrajectoryRevision();
  }
  const TeamCounts& counts() const { return counts_; }

 private:
  TeamPipeline(const PipelineOptions& options, const TeamOptions& team_options,
               std::vector<Eigen::Matrix2d> sighting_noise, std::shared_ptr<TeamFilter> shared,
               std::vector<std::unique_ptr<SlamPipeline>> robots, std::vector<bool> merged);

  Status CheckRobot(int r) const;           // INVALID_ARGUMENT naming the team's robots.
  Status AfterInput(int r, Status status);  // Searches an unmerged robot's map for a merge.
  void TryMerge(int r);
  // The robot's landmarks (`points`, in some frame of its own) in the team's map, by identity
  // or constellation: the pairs (point id, team id) and the transform of the unweighted fit;
  // false when too few are found (or, counted, when ambiguous, with last_refusal_).
  bool FindOwnMap(const std::vector<LandmarkEstimate>& points, Pose2* team_T_points,
                  std::vector<std::pair<int64_t, int64_t>>* pairs, std::string* evidence);
  // Every pair within the gate of its match after the fit, spread enough to fix the rotation;
  // false (counted, with last_refusal_) otherwise.
  bool CheckMerge(const std::vector<LandmarkEstimate>& points,
                  const std::vector<std::pair<int64_t, int64_t>>& pairs, const Pose2& team_T_points,
                  const std::string& evidence);
  PoseEstimate WeightedFit(const std::vector<LandmarkEstimate>& points,
                           const std::vector<std::pair<int64_t, int64_t>>& pairs,
                           const Pose2& start) const;
  void JoinOwnMap(int r, const EkfSlam& own);  // TeamOptions::merge_own_map.
  // A sighting between unmerged robot `r` and a merged one, as a link of the two frames; then a
  // merge by the links.
  void LinkFrames(int r, int observer, const Eigen::Vector2d& own_point,
                  const Eigen::Vector2d& team_point, double time, double merged_var, double range);
  // Joins robot r at `fitted` (its pose in the team's frame), with the evidence in words.
  void Join(int r, const PoseEstimate& fitted, const std::string& evidence, int landmarks,
            double rms_m, int landmarks_left);

  PipelineOptions options_;
  TeamOptions team_options_;
  std::vector<Eigen::Matrix2d> sighting_noise_;  // Of a sighting, by its observer.
  std::shared_ptr<TeamFilter> shared_;
  EkfSlam* ekf_;  // shared_ when it is the EKF (what merges of unknown starts need), else null.
  std::vector<std::unique_ptr<SlamPipeline>> robots_;
  std::vector<bool> merged_;
  // An unmerged robot's corrections at its last search.
  std::vector<int64_t> searched_corrections_;
  struct FrameLink {
    double time = 0.0;
    Eigen::Vector2d own =
        Eigen::Vector2d::Zero();  // A robot's position in the unmerged robot's frame,
    Eigen::Vector2d team = Eigen::Vector2d::Zero();  // and in the team's.
    double var_m2 = 0.0;        // Its position variance: the sighting's and the merged robot's,
    double own_trace_m2 = 0.0;  // and the unmerged robot's position variance (trace) when made.
  };
  std::vector<std::deque<FrameLink>> links_;  // Per unmerged robot, the newest window.
  std::vector<TeamMerge> merges_;
  std::string last_refusal_;
  Random random_;
  TeamCounts counts_;
  // Per (observer, observed): the robots' poses at the pair's last used sighting.
  std::map<std::pair<int, int>, std::pair<Pose2, Pose2>> last_sighting_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_TEAM_PIPELINE_H_
