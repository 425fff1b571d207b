#ifndef RSP_CORE_PIPELINE_SLAM_PIPELINE_H_
#define RSP_CORE_PIPELINE_SLAM_PIPELINE_H_

#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/association/associations.h"
#include "core/common/stage_timer.h"
#include "core/filter/ekf_slam.h"
#include "core/filter/particles.h"
#include "core/filter/slam_filter.h"
#include "core/map/map_maintenance.h"
#include "core/map/relocalizer.h"
#include "core/map/starting_map.h"
#include "core/motion/calibration.h"
#include "core/motion/motion_model.h"
#include "core/pipeline/consistency_monitor.h"
#include "core/pipeline/pipeline_options.h"
#include "core/pipeline/pipeline_stages.h"
#include "core/sensor/extractors.h"
#include "core/sensor/odometry_tracker.h"
#include "core/smoother/pose_graph.h"

namespace rsp::core {

struct PipelineCounts {
  int64_t odometry = 0;
  int64_t controls = 0;
  int64_t scans = 0;
  int64_t observation_sets = 0;  // Admitted (some wait for odometry to cover them).
  int64_t corrections = 0;       // Applied: association, update and maintenance ran.
  int64_t observations = 0;
  int64_t out_of_range_observations = 0;  // Given ones outside the laser's limits: left out.
  int64_t matched = 0;
  int64_t unmatched = 0;
  int64_t applied_without_motion =
      0;  // Sets applied at the current state (no odometry covered them).
  int64_t rejected_inputs = 0;
  int64_t invalid_associations = 0;  // Scans whose matches the filter refused (see Correct).
  int64_t time_gaps = 0;         // Jumps past max_time_jump_s accepted once confirmed (AdmitTime).
  int64_t fused_detections = 0;  // Objects several extractors saw, counted once (extractors.h).

  PipelineCounts& operator+=(const PipelineCounts& o) {
    for (auto [mine, theirs] : {std::pair{&odometry, o.odometry},
                                {&controls, o.controls},
                                {&scans, o.scans},
                                {&observation_sets, o.observation_sets},
                                {&corrections, o.corrections},
                                {&observations, o.observations},
                                {&out_of_range_observations, o.out_of_range_observations},
                                {&matched, o.matched},
                                {&unmatched, o.unmatched},
                                {&applied_without_motion, o.applied_without_motion},
                                {&rejected_inputs, o.rejected_inputs},
                                {&invalid_associations, o.invalid_associations},
                                {&time_gaps, o.time_gaps},
                                {&fused_detections, o.fused_detections}}) {
      *mine += theirs;
    }
    return *this;
  }
};

// The estimate after a step: robot pose with 3x3 covariance, confirmed then tentative landmarks.
struct SlamEstimate {
  double time = 0.0;
  PoseEstimate pose;
  std::vector<LandmarkEstimate> landmarks;
};

// INVALID_ARGUMENT unless the pose and covariance are finite and within the filters' range.
Status ValidateInitialPose(const PoseEstimate& initial);

// The paper's pipeline: sensor observation -> Bayesian prediction -> data association ->
// Bayesian update -> map maintenance, fed by multi-rate input. Odometry (~100 Hz) drives
// prediction; before each scan (~10 Hz) the filter predicts to exactly the scan's time (see
// ScanTiming), then updates. Every Add* call either applies its input or returns an error and
// leaves the state as it was. Not thread-safe: one owner.
class SlamPipeline {
 public:
  SlamPipeline(const PipelineOptions& options, PipelineStages stages);

  // Validates the starting map and builds the default stages.
  static Status Create(const ValidPipelineOptions& options, const PoseEstimate& initial,
                       std::unique_ptr<SlamPipeline>* pipeline, const StartingMap& map = {});
  // The same for options not validated yet (an in-process caller's own).
  static Status Create(const PipelineOptions& options, const PoseEstimate& initial,
                       std::unique_ptr<SlamPipeline>* pipeline, const StartingMap& map = {});

  // A session's motion comes from odometry poses or from controls, whichever comes first; the
  // other kind is then rejected (both would count the same motion twice).
  Status AddOdometry(const OdometryPose& odometry);  // Player position2d odometric pose.
  Status AddControl(const ControlInput& control);    // (v, omega) or (speed, steering).
  Status AddScan(const LaserScan& scan);
  // Pre-extracted features; those outside the laser's [min_range_m, max_range_m] are not used.
  Status AddObservations(const ObservationSet& observations);

  // Applies every observation set still waiting for odometry at the current state.
  void Flush();

  // The input has ended: Flush, then the filter's last step (a smoother's full optimization).
  void Finish();

  SlamEstimate Estimate() const;
  PoseEstimate pose() const { return stages_.filter->pose(); }
  double time() const { return filter_time_.value_or(0.0); }
  const StageTimes& stage_times() const { return times_; }
  const PipelineCounts& counts() const { return counts_; }
  const MapMaintenanceCounts& maintenance_counts() const { return stages_.maintenance->counts(); }
  const std::string& last_merge_refusal() const {
    return stages_.maintenance->last_merge_refusal();
  }
  const PipelineOptions& options() const { return options_; }
  size_t filter_memory_bytes() const { return stages_.filter->memory_bytes(); }
  const SlamFilter& filter() const { return *stages_.filter; }  // Diagnostics and benches.
  int64_t skipped_updates() const { return stages_.filter->skipped_updates(); }

  // What a publisher of the estimate needs, at the cost of what changed: the filter's
  // landmark changes since the last call, one confirmed landmark, the tentative landmarks (few:
  // those recently seen near the sensor) and the filter's revisions of past poses.
  LandmarkChanges TakeLandmarkChanges() { return stages_.filter->TakeLandmarkChanges(); }
  std::optional<LandmarkEstimate> landmark(int64_t id) const {
    return stages_.filter->landmark(id);
  }
  std::vector<LandmarkEstimate> confirmed_landmarks() const { return stages_.filter->landmarks(); }
  std::vector<LandmarkEstimate> tentative_landmarks() const {
    return stages_.maintenance->tentative();
  }
  std::optional<TrajectoryRevision> TakeTrajectoryRevision() {
    return stages_.filter->TakeTrajectoryRevision();
  }
  int robot_count() const { return stages_.filter->robot_count(); }
  // Localization sessions: searching or locked, and what happened last.
  const RelocalizationStatus* relocalization() const {
    return stages_.relocalizer ? &stages_.relocalizer->status() : nullptr;
  }

  // Hands the estimate to another filter (a team robot whose own map joined the team's): the
  // clocks, held motion, waiting observation sets and health stay; map maintenance and revisit
  // recognition start again (their bookkeeping is by the old filter's landmark ids).
  void ReplaceFilter(std::unique_ptr<SlamFilter> filter);

  // The pipeline's whole state (clocks, held motion, waiting observation sets, counts, the
  // filter and map maintenance) as bytes, and back into a pipeline built with the same options
  // and stages: a session's snapshot, after which both run on bit for bit alike (stage times
  // are not kept). false: a stage cannot be saved. After a failed load, discard the pipeline.
  bool SaveState(StateWriter* out) const;
  Status LoadState(StateReader* in);
  std::optional<int> pose_particle_count() const { return stages_.filter->pose_particle_count(); }
  std::optional<double> effective_sample_size() const {
    return stages_.filter->effective_sample_size();
  }
  std::optional<CalibrationEstimate> calibration() const { return stages_.filter->calibration(); }
  const ConsistencyReport& consistency() const { return monitor_.report(); }
  // Revisit recognition (revisits.enabled): its counts, and the last revisit in words.
  const RevisitCounts* revisit_counts() const {
    return stages_.revisits ? &stages_.revisits->counts() : nullptr;
  }
  const std::string& last_revisit() const { return last_revisit_; }

 private:
  // The motion per dt past motion_time_, as last seen: the last odometry increment spread
  // evenly over its span, or the held control. Plain data, so that a snapshot keeps it.
  struct MotionRate {
    enum class Kind : uint8_t { kNone, kOdometry, kControl };
    Kind kind = Kind::kNone;
    Increment whole;  // kOdometry: the increment over `span` seconds.
    double span = 1.0;
    Eigen::Vector2d u = Eigen::Vector2d::Zero();  // kControl.
  };
  Increment RateOver(double dt) const;  // The motion over dt past motion_time_ at rate_.

  // Applies the motion `whole` known over (motion_time_, t_end], less what extrapolation already
  // applied; `rate` gives the motion over dt after t_end, for extrapolating to later scans.
  void ApplyMotion(double t_end, const Increment& whole, const MotionRate& rate);
  // Moves the filter from filter_time_ to t_end, stopping at each pending observation set on
  // the way to update; increment_over(dt) is the motion over a part of length dt.
  void AdvanceTo(double t_end, const std::function<Increment(double)>& increment_over);
  // Validates and admits an observation set (from_outside: pre-extracted, range-limited here).
  Status Admit(const ObservationSet& observations, bool from_outside);
  void StartClock(double time);  // The first motion input: sets the clocks, flushes waiters.
  void Predict(const Increment& increment, double dt);
  void Correct(const ObservationSet& observations);
  // Widens the pose by a recognised revisit's correction; its matches become the scan's.
  Association ApplyRevisit(const Revisit& revisit, const std::vector<RangeBearing>& scan);
  // Feeds the monitor one scan's matches and rejections, and inflates the pose covariance after
  // a run of rejections (ConsistencyOptions). `whitened`: the matches' innovations, pre-update.
  void Monitor(const std::vector<RangeBearing>& observations, const Association& association,
               const std::vector<Eigen::Vector2d>& whitened);
  enum class MotionSource { kOdometry, kControls };
  Status Reject(Status status);
  Status CheckMotionSource(MotionSource source) const;  // FAILED_PRECONDITION for the other kind.
  // INVALID_ARGUMENT for a time past kMaxRobotTime, or jumping past max_time_jump_s until
  // time_jump_confirmations inputs in a row confirm it; then the jump is a gap (counted).
  Status AdmitTime(double time);

  PipelineOptions options_;
  PipelineStages stages_;
  OdometryTracker odometry_;
  std::optional<ControlInput> last_control_;
  std::optional<MotionSource> motion_source_;  // Set by the first accepted motion input.
  std::optional<double> filter_time_;          // The time the estimate stands at.
  std::optional<double> motion_time_;  // Motion is known up to here (last odometry/control).
  Increment extrapolated_;             // Motion applied past motion_time_ by extrapolation.
  MotionRate rate_;
  std::optional<double> last_observation_time_;
  // A jump past max_time_jump_s not yet confirmed: the inputs that agree on it so far.
  struct UnconfirmedJump {
    double newest = 0.0;
    int64_t inputs = 0;
  };
  std::optional<UnconfirmedJump> jump_;
  std::deque<ObservationSet> pending_;
  StageTimes times_;
  PipelineCounts counts_;
  ConsistencyMonitor monitor_;
  // Rejected sightings since the last scan whose matches outnumbered its rejections.
  struct RejectionRun {
    int64_t count = 0;
    int64_t positive_bearing = 0;  // Of those, with a positive bearing innovation.
    double max_range2 = 0.0;       // Largest squared range innovation, m^2.
    double max_bearing2 = 0.0;     // Largest squared bearing innovation, rad^2.
  };
  RejectionRun run_;
  std::string last_revisit_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_SLAM_PIPELINE_H_
