#include "core/eval/experiment.h"

#include <algorithm>
#include <chrono>
#include <iterator>

namespace rsp::core {

Pose2 DeadReckoning::Track(const Pose2& odometry) {
  if (!origin_) origin_ = odometry;
  return start_.Compose(origin_->Inverse().Compose(odometry));
}

void ScoreExperiment(const Scenario& scenario, ExperimentResult* result) {
  result->trajectory = EvaluateTrajectory(result->samples);
  std::vector<Eigen::Vector2d> truth;
  for (const auto& cylinder : scenario.world.cylinders) truth.push_back(cylinder.center);
  result->map = EvaluateMap(result->final_estimate.landmarks, truth, 0.3);
}

PipelineOptions DefaultPipelineOptions(const Scenario& scenario) {
  PipelineOptions options;
  options.laser = scenario.laser;
  options.association.search_radius_m = scenario.laser.max_range_m + 0.5;
  return options;
}

namespace {

// The samples with each estimate replaced by the revised pose taken last before it, within
// 20 ms (a scan's keyframe, one odometry tick or so before the sample; samples without one
// keep theirs).
std::vector<TrajectorySample> Smoothed(std::vector<TrajectorySample> samples,
                                       const TrajectoryRevision& revision) {
  const auto& poses = revision.poses;
  for (TrajectorySample& sample : samples) {
    const auto after = std::upper_bound(
        poses.begin(), poses.end(), sample.time,
        [](double time, const std::pair<PoseKey, Pose2>& pose) { return time < pose.first.time; });
    if (after == poses.begin()) continue;
    const auto& [key, pose] = *std::prev(after);
    if (sample.time - key.time <= 0.02) sample.estimate = pose;
  }
  return samples;
}

}  // namespace

Status RunSimulatedExperiment(const Scenario& scenario, const SimulatorOptions& simulator,
                              const PipelineOptions& options, uint64_t seed,
                              ExperimentResult* result, const ExperimentStart& start_from) {
  RSP_RETURN_IF_ERROR(simulator.Validate());
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<SlamPipeline> pipeline;
  PoseEstimate initial;
  initial.pose = scenario.initial_pose;
  initial.covariance = Eigen::Matrix3d::Identity() * 1e-8;
  RSP_RETURN_IF_ERROR(SlamPipeline::Create(options, start_from.initial.value_or(initial), &pipeline,
                                           start_from.map));

  *result = ExperimentResult();
  Simulator sim(scenario, simulator, seed);
  SimulationStep step;
  DeadReckoning dead_reckoning(scenario.initial_pose);
  Pose2 previous_truth = scenario.initial_pose;
  while (sim.Next(&step)) {
    result->distance_m += (step.true_pose.translation() - previous_truth.translation()).norm();
    previous_truth = step.true_pose;
    const Pose2 dead_reckoned = dead_reckoning.Track(step.odometry.pose);
    if (step.scan) RSP_RETURN_IF_ERROR(pipeline->AddScan(*step.scan));
    RSP_RETURN_IF_ERROR(pipeline->AddOdometry(step.odometry));
    if (step.scan) {
      // The scan's update ran inside AddOdometry, at the scan's time; compare at this tick.
      result->samples.push_back({step.time, pipeline->pose().pose, step.true_pose, dead_reckoned});
    }
    result->duration_s = step.time;
  }
  pipeline->Finish();
  result->final_estimate = pipeline->Estimate();
  if (const std::optional<TrajectoryRevision> revision = pipeline->TakeTrajectoryRevision()) {
    result->smoothed = Smoothed(result->samples, *revision);
  }
  ScoreExperiment(scenario, result);
  result->stage_times = pipeline->stage_times();
  result->counts = pipeline->counts();
  result->maintenance = pipeline->maintenance_counts();
  result->consistency = pipeline->consistency();
  result->pose_particles = pipeline->pose_particle_count();
  result->calibration = pipeline->calibration();
  if (const RelocalizationStatus* status = pipeline->relocalization()) {
    result->relocalization = *status;
  }
  result->wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return Status::Ok();
}

}  // namespace rsp::core
