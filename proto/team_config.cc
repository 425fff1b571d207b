#include "proto/team_config.h"

#include <string>

#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/option_binding.h"

namespace rsp::proto {
namespace {

using internal::Binding;
using internal::Scalar;
using T = core::TeamOptions;

// TeamConfig's scalar options, one line each (the robots and the sighting noise are read apart).
const std::vector<Binding<T>>& TeamBindings() {
  static const auto* const bindings = new std::vector<Binding<T>>{
      Scalar<T>(
          "min_relative_motion_m", [](auto& o) -> auto& { return o.min_relative_motion_m; }),
      Scalar<T>(
          "max_heading_sigma_rad", [](auto& o) -> auto& { return o.max_heading_sigma_rad; }),
      Scalar<T>(
          "merge_min_landmarks", [](auto& o) -> auto& { return o.merge_min_landmarks; }),
      Scalar<T>(
          "merge_min_spread_m", [](auto& o) -> auto& { return o.merge_min_spread_m; }),
      Scalar<T>(
          "merge_margin_landmarks", [](auto& o) -> auto& { return o.merge_margin_landmarks; }),
      Scalar<T>(
          "merge_max_sigma_m", [](auto& o) -> auto& { return o.merge_max_sigma_m; }),
      Scalar<T>(
          "merge_max_sigma_rad", [](auto& o) -> auto& { return o.merge_max_sigma_rad; }),
      Scalar<T>(
          "merge_prior_sigma_m", [](auto& o) -> auto& { return o.merge_prior_sigma_m; }),
      Scalar<T>(
          "merge_prior_sigma_rad", [](auto& o) -> auto& { return o.merge_prior_sigma_rad; }),
      Scalar<T>(
          "merge_own_map", [](auto& o) -> auto& { return o.merge_own_map; }),
      Scalar<T>(
          "merge_min_links", [](auto& o) -> auto& { return o.merge_min_links; }),
      Scalar<T>(
          "merge_link_window_s", [](auto& o) -> auto& { return o.merge_link_window_s; }),
      Scalar<T>(
          "max_robots", [](auto& o) -> auto& { return o.max_robots; }),
  };
  return *bindings;
}

}  // namespace

core::Status FromProto(const pb::Pose2& pose, const google::protobuf::RepeatedField<double>& cov,
                       const std::string& field, core::PoseEstimate* start) {
  start->pose = FromProto(pose);
  if (!start->pose.IsFinite()) {
    return core::Status::InvalidArgument(field + "_pose must be finite");
  }
  start->pose.theta = core::WrapAngle(start->pose.theta);
  if (cov.empty()) {
    start->covariance = Eigen::Matrix3d::Identity() * 1e-8;
    return core::Status::Ok();
  }
  if (cov.size() != 9) {
    return core::Status::InvalidArgument(field +
                                         "_covariance must have 9 values (row-major 3x3), got " +
                                         std::to_string(cov.size()));
  }
  start->covariance = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(cov.data());
  if (!start->covariance.allFinite() ||
      !start->covariance.isApprox(start->covariance.transpose()) ||
      start->covariance.diagonal().minCoeff() < 0.0) {
    return core::Status::InvalidArgument(
        field + "_covariance must be finite and symmetric with a non-negative diagonal");
  }
  return core::Status::Ok();
}

core::Status FromProto(const pb::TeamConfig& config, const pb::SessionConfig& session,
                       core::TeamSetup* team) {
  const int robots = config.robots_size();
  if (robots < 1 || robots > core::TeamPipeline::kMaxRobots) {
    return core::Status::InvalidArgument("team.robots: a team has 1 to " +
                                         std::to_string(core::TeamPipeline::kMaxRobots) +
                                         " robots, got " + std::to_string(robots));
  }
  core::TeamSetup setup;
  RSP_RETURN_IF_ERROR(internal::Apply(config, TeamBindings(), &setup.options));
  if (config.has_sighting_noise()) {
    core::ObservationNoiseOptions noise;
    if (config.sighting_noise().has_range_sigma_m())
      noise.range_sigma_m = config.sighting_noise().range_sigma_m();
    if (config.sighting_noise().has_bearing_sigma_rad())
      noise.bearing_sigma_rad = config.sighting_noise().bearing_sigma_rad();
    setup.options.sighting_noise = noise;
  }
  bool own_configs = false;
  for (const pb::TeamRobot& robot : config.robots()) own_configs |= robot.has_config();
  for (int r = 0; r < robots; ++r) {
    const pb::TeamRobot& robot = config.robots(r);
    const std::string field = "team.robots[" + std::to_string(r) + "]";
    core::PoseEstimate start;
    RSP_RETURN_IF_ERROR(
        FromProto(robot.initial_pose(), robot.initial_covariance(), field + ".initial", &start));
    setup.starts.push_back(start);
    if (robot.unknown_start()) setup.options.unknown_starts.push_back(r);
    if (!own_configs) continue;
    pb::SessionConfig mine = session;
    if (robot.config().extractors_size() > 0) mine.clear_extractors();
    mine.MergeFrom(robot.config());
    core::PipelineOptions options;
    if (const core::Status status = FromProto(mine, &options); !status.ok()) {
      return core::Status::InvalidArgument(field + ".config: " + status.message());
    }
    setup.options.robot_options.push_back(std::move(options));
  }
  *team = std::move(setup);
  return core::Status::Ok();
}

void ToProto(const core::TeamSetup& team, pb::TeamConfig* config) {
  config->Clear();
  internal::Write(team.options, TeamBindings(), config);
  if (team.options.sighting_noise) {
    if (team.options.sighting_noise->range_sigma_m) {
      config->mutable_sighting_noise()->set_range_sigma_m(
          *team.options.sighting_noise->range_sigma_m);
    }
    config->mutable_sighting_noise()->set_bearing_sigma_rad(
        team.options.sighting_noise->bearing_sigma_rad);
  }
  for (size_t r = 0; r < team.starts.size(); ++r) {
    pb::TeamRobot* robot = config->add_robots();
    ToProto(team.starts[r].pose, robot->mutable_initial_pose());
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) robot->add_initial_covariance(team.starts[r].covariance(i, j));
    for (const int unknown : team.options.unknown_starts)
      robot->set_unknown_start(robot->unknown_start() || unknown == static_cast<int>(r));
  }
}

}  // namespace rsp::proto
