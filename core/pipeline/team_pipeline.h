#ifndef RSP_CORE_PIPELINE_TEAM_PIPELINE_H_
#define RSP_CORE_PIPELINE_TEAM_PIPELINE_H_

#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "core/filter/ekf_slam.h"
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
  // The noise of sightings of robots; unset: the landmark sightings' (observation_noise).
  std::optional<ObservationNoiseOptions> sighting_noise;
  // A pair's sighting is used only once the two robots have moved apart or turned this much
  // (metres, and radians times this) since its last used one: sightings from one relative pose
  // share their errors (the marker's offset, the camera's bias), so they are not independent
  // evidence. 0: every sighting is used. Skipped ones are counted.
  double min_relative_motion_m = 0.0;
  // A sighting is used only while both robots' heading sigmas are below this (rad): an EKF
  // linearised at a heading that far off turns a position correction into a wrong heading (a
  // robot standing still gains heading variance from its turn-bias calibration). 0: no bound.
  double max_heading_sigma_rad = 0.0;
};

struct TeamCounts {
  int64_t robot_sightings = 0;  // Given.
  int64_t applied = 0;
  int64_t rejected_by_gate = 0;  // Innovation past association.gate_chi2: a wrong reading.
  int64_t out_of_time = 0;       // A robot's estimate stood too far from the sighting's time.
  int64_t repeated = 0;  // From nearly the same relative pose as the pair's last (TeamOptions).
  int64_t uncertain_heading = 0;  // A robot's heading sigma was above max_heading_sigma_rad.
};

// Several robots building one map (issue 34): one SlamPipeline per robot, with its own clock,
// motion input, association, map maintenance and health, each estimating through its
// TeamMember view of one shared EKF (robot blocks r_0 .. r_{R-1}, then the landmarks). A robot's
// inputs go to robot(r) exactly as to a single-robot pipeline; sightings of one robot by another
// join their blocks. Robots' clocks share one time base and are fed in time order.
// Today: the EKF, known initial poses, mapping; not saved in snapshots.
class TeamPipeline {
 public:
  // A sighting is applied only when both robots' estimates stand within this of its time (the
  // EKF keeps each robot's latest pose, not its past ones).
  static constexpr double kMaxSightingSkewS = 0.05;
  static constexpr int kMaxRobots = 64;

  // INVALID_ARGUMENT for invalid options, an algorithm other than the EKF, a localization or
  // continued map, or no robot or an invalid initial pose (naming the robot).
  static Status Create(const PipelineOptions& options, const std::vector<PoseEstimate>& robots,
                       std::unique_ptr<TeamPipeline>* team, const TeamOptions& team_options = {});

  int robot_count() const { return static_cast<int>(robots_.size()); }
  SlamPipeline& robot(int r) { return *robots_[r]; }
  const SlamPipeline& robot(int r) const { return *robots_[r]; }

  // INVALID_ARGUMENT for an unknown robot, a robot sighting itself or a non-finite or
  // non-positive range; FAILED_PRECONDITION when a robot's estimate stands more than
  // kMaxSightingSkewS from the sighting's time, or the innovation fails the gate (both counted;
  // nothing changes). Its noise is TeamOptions::sighting_noise.
  Status AddRobotSighting(const RobotSighting& sighting);

  void Finish();  // Every robot's input has ended.

  PoseEstimate pose(int r) const { return shared_->robot_pose(r); }
  std::vector<LandmarkEstimate> landmarks() const { return shared_->landmarks(); }
  const EkfSlam& filter() const { return *shared_; }
  const TeamCounts& counts() const { return counts_; }

 private:
  TeamPipeline(const PipelineOptions& options, const TeamOptions& team_options,
               const Eigen::Matrix2d& sighting_noise, std::shared_ptr<EkfSlam> shared,
               std::vector<std::unique_ptr<SlamPipeline>> robots);

  PipelineOptions options_;
  TeamOptions team_options_;
  Eigen::Matrix2d sighting_noise_;
  // Per (observer, observed): the robots' poses at the pair's last used sighting.
  std::map<std::pair<int, int>, std::pair<Pose2, Pose2>> last_sighting_;
  std::shared_ptr<EkfSlam> shared_;
  std::vector<std::unique_ptr<SlamPipeline>> robots_;
  TeamCounts counts_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_TEAM_PIPELINE_H_
