#include "core/pipeline/team_pipeline.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <string>
#include <utility>

#include "core/filter/team_member.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/pipeline_stages.h"

namespace rsp::core {

Status TeamPipeline::Create(const PipelineOptions& options, const std::vector<PoseEstimate>& robots,
                            std::unique_ptr<TeamPipeline>* team, const TeamOptions& team_options) {
  ValidPipelineOptions valid;
  RSP_RETURN_IF_ERROR(ValidPipelineOptions::Make(options, &valid));
  const ObservationNoiseOptions sighting_noise =
      team_options.sighting_noise.value_or(options.observation_noise);
  if (const Status status = sighting_noise.Validate(); !status.ok()) {
    return Status::InvalidArgument("robot sighting noise: " + status.message());
  }
  if (options.algorithm != Algorithm::kEkf) {
    return Status::InvalidArgument(
        "several robots share one map with the EKF only (the smoother, MPF and FastSLAM 2.0 "
        "estimate one robot)");
  }
  if (robots.empty() || robots.size() > static_cast<size_t>(kMaxRobots)) {
    return Status::InvalidArgument("a team has 1 to " + std::to_string(kMaxRobots) +
                                   " robots, got " + std::to_string(robots.size()));
  }
  for (size_t r = 0; r < robots.size(); ++r) {
    if (const Status status = ValidateInitialPose(robots[r]); !status.ok()) {
      return Status::InvalidArgument("robot " + std::to_string(r) + ": " + status.message());
    }
  }
  const RangeBearingModel sensor(options.laser.robot_T_sensor);
  const CalibrationSetup calibration{options.calibration, TurnBiasPerSecond(options.motion.type)};
  auto shared = std::make_shared<EkfSlam>(robots, MakeMotionModel(options.motion),
                                          options.motion.noise, sensor, calibration, options.ekf);
  std::vector<std::unique_ptr<SlamPipeline>> pipelines;
  for (size_t r = 0; r < robots.size(); ++r) {
    PipelineStages stages = MakePipelineStages(*valid, robots[r]);
    stages.filter = std::make_unique<TeamMember>(shared, static_cast<int>(r));
    pipelines.push_back(std::make_unique<SlamPipeline>(*valid, std::move(stages)));
  }
  team->reset(new TeamPipeline(*valid, team_options, sighting_noise.Covariance(options.laser),
                               std::move(shared), std::move(pipelines)));
  return Status::Ok();
}

TeamPipeline::TeamPipeline(const PipelineOptions& options, const TeamOptions& team_options,
                           const Eigen::Matrix2d& sighting_noise, std::shared_ptr<EkfSlam> shared,
                           std::vector<std::unique_ptr<SlamPipeline>> robots)
    : options_(options),
      team_options_(team_options),
      sighting_noise_(sighting_noise),
      shared_(std::move(shared)),
      robots_(std::move(robots)) {}

Status TeamPipeline::AddRobotSighting(const RobotSighting& sighting) {
  const int robots = robot_count();
  if (sighting.observer < 0 || sighting.observer >= robots || sighting.observed < 0 ||
      sighting.observed >= robots || sighting.observer == sighting.observed) {
    return Status::InvalidArgument("a robot sighting names robots 0 to " +
                                   std::to_string(robots - 1) + ", two different ones; got " +
                                   std::to_string(sighting.observer) + " seeing " +
                                   std::to_string(sighting.observed));
  }
  if (!std::isfinite(sighting.time) || !std::isfinite(sighting.bearing) ||
      !(sighting.range > 0.0) || !std::isfinite(sighting.range)) {
    return Status::InvalidArgument(
        "a robot sighting needs a finite time and bearing and a "
        "positive finite range");
  }
  ++counts_.robot_sightings;
  for (const int r : {sighting.observer, sighting.observed}) {
    if (std::abs(robots_[r]->time() - sighting.time) > kMaxSightingSkewS) {
      ++counts_.out_of_time;
      return Status::FailedPrecondition("robot " + std::to_string(r) + "'s estimate stands at " +
                                        std::to_string(robots_[r]->time()) +
                                        " s, the sighting is at " + std::to_string(sighting.time) +
                                        " s: feed the robots in time order");
    }
  }
  const PoseEstimate observer_estimate = shared_->robot_pose(sighting.observer);
  const PoseEstimate observed_estimate = shared_->robot_pose(sighting.observed);
  const double max_heading_var =
      team_options_.max_heading_sigma_rad * team_options_.max_heading_sigma_rad;
  if (max_heading_var > 0.0 && (observer_estimate.covariance(2, 2) > max_heading_var ||
                                observed_estimate.covariance(2, 2) > max_heading_var)) {
    ++counts_.uncertain_heading;
    return Status::Ok();
  }
  const Pose2& observer = observer_estimate.pose;
  const Pose2& observed = observed_estimate.pose;
  const auto pair = std::make_pair(sighting.observer, sighting.observed);
  if (const auto last = last_sighting_.find(pair);
      last != last_sighting_.end() && team_options_.min_relative_motion_m > 0.0) {
    // How far the seen robot moved in the observer's frame (its turn counted at its range), and
    // how far the observer moved: the ways a new sighting can differ from the last one.
    const Pose2 now = observer.Inverse().Compose(observed);
    const Pose2 then = last->second.first.Inverse().Compose(last->second.second);
    const double change = (now.translation() - then.translation()).norm() +
                          std::abs(WrapAngle(now.theta - then.theta)) * now.translation().norm() +
                          (observer.translation() - last->second.first.translation()).norm();
    if (change < team_options_.min_relative_motion_m) {
      ++counts_.repeated;
      return Status::Ok();
    }
  }
  RangeBearing z;
  z.range = sighting.range;
  z.bearing = sighting.bearing;
  z.covariance = sighting_noise_;
  shared_->SelectRobot(sighting.observer);
  const LandmarkPrediction predicted = shared_->PredictRobotObservation(sighting.observed);
  const Eigen::Vector2d nu(z.range - predicted.z_hat.x(),
                           WrapAngle(z.bearing - predicted.z_hat.y()));
  const Eigen::Matrix2d S = predicted.covariance + z.covariance;
  if (nu.dot(S.ldlt().solve(nu)) > options_.association.gate_chi2) {
    ++counts_.rejected_by_gate;
    return Status::FailedPrecondition("the sighting of robot " + std::to_string(sighting.observed) +
                                      " by robot " + std::to_string(sighting.observer) +
                                      " is outside the gate");
  }
  RSP_RETURN_IF_ERROR(shared_->ObserveRobot(sighting.observed, z));
  ++counts_.applied;
  last_sighting_[pair] = {observer, observed};
  return Status::Ok();
}

void TeamPipeline::Finish() {
  for (auto& robot : robots_) robot->Finish();
}

}  // namespace rsp::core
