#ifndef RSP_CORE_EVAL_EXPERIMENT_H_
#define RSP_CORE_EVAL_EXPERIMENT_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "core/eval/metrics.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/simulator.h"

namespace rsp::core {

// A simulated experiment run in process: scenario + simulator + pipeline, scored against truth.
struct ExperimentResult {
  TrajectoryAccuracy trajectory;
  MapAccuracy map;
  std::vector<TrajectorySample> samples;  // One per scan, after its update.
  // The samples at the end, the smoother's revisions applied (the online estimate is
  // `samples`); empty when nothing revised the past.
  std::vector<TrajectorySample> smoothed;
  SlamEstimate final_estimate;
  StageTimes stage_times;
  PipelineCounts counts;
  MapMaintenanceCounts maintenance;
  double duration_s = 0.0;                             // Simulated robot time.
  double distance_m = 0.0;                             // Distance driven (ground truth).
  double wall_time_s = 0.0;                            // Time the whole run took here.
  std::optional<RelocalizationStatus> relocalization;  // Localization runs.
  ConsistencyReport consistency;                       // At the end of the run.
  std::optional<CalibrationEstimate> calibration;      // When the run calibrates.
  std::optional<int> pose_particles;                   // Particle filters: in use at the end.
};

// How an experiment starts: from a saved map (localization, continuing), at another pose.
struct ExperimentStart {
  StartingMap map;
  std::optional<PoseEstimate> initial;  // Unset: the scenario's start pose, known.
};

// Dead reckoning for comparison: the odometric poses mapped onto the known start pose.
class DeadReckoning {
 public:
  explicit DeadReckoning(const Pose2& start) : start_(start) {}
  Pose2 Track(const Pose2& odometry);

 private:
  Pose2 start_;
  std::optional<Pose2> origin_;
};

// Fills result->trajectory and result->map from result->samples and result->final_estimate.
void ScoreExperiment(const Scenario& scenario, ExperimentResult* result);

// The pipeline options matching a scenario's laser (the rest at their defaults).
PipelineOptions DefaultPipelineOptions(const Scenario& scenario);

// Runs the scenario through a pipeline built from `options`. Fails only on invalid options.
Status RunSimulatedExperiment(const Scenario& scenario, const SimulatorOptions& simulator,
                              const PipelineOptions& options, uint64_t seed,
                              ExperimentResult* result, const ExperimentStart& start = {});

}  // namespace rsp::core

#endif  // RSP_CORE_EVAL_EXPERIMENT_H_
