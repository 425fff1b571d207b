#include "clients/datasets/simulated_team.h"

#include <cmath>
#include <random>

#include "core/observation/range_bearing_model.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "proto/conversion.h"

namespace rsp::clients {

core::Status SimulateTeam(const SimulatedTeamOptions& team, const core::PipelineOptions& options,
                          std::vector<Dataset>* robots) {
  if (team.robots < 1 || team.robots > SimulatedTeamOptions::kMaxRobots) {
    return core::Status::InvalidArgument("a simulated team has 1 to " +
                                         std::to_string(SimulatedTeamOptions::kMaxRobots) +
                                         " robots, not " + std::to_string(team.robots));
  }
  std::optional<core::Scenario> base = core::ScenarioByName(team.scenario, team.seed);
  if (!base || !base->closed_loop) {
    return core::Status::InvalidArgument("no closed-loop scenario named '" + team.scenario +
                                         "' to spread a team along");
  }
  if (team.laps) base->laps = *team.laps;
  const std::vector<core::Scenario> scenarios = core::SpreadAlongTheLoop(*base, team.robots);
  std::vector<core::Simulator> simulators;
  robots->assign(scenarios.size(), Dataset());
  for (size_t r = 0; r < scenarios.size(); ++r) {
    simulators.emplace_back(scenarios[r], core::SimulatorOptions{}, team.seed + r);
    Dataset& d = (*robots)[r];
    d.name = scenarios[r].name;
    d.initial_pose = scenarios[r].initial_pose;
    d.initial_pose_method = "the simulation's true start";
    d.observation_model = "raw laser scans; sightings of robots from the true poses";
  }
  const core::RangeBearingModel sensor(options.laser.robot_T_sensor);
  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  std::mt19937_64 rng(team.seed);
  std::normal_distribution<double> gauss;
  std::vector<core::SimulationStep> steps(scenarios.size());
  std::vector<bool> running(scenarios.size(), true);
  for (bool any = true; any;) {
    any = false;
    for (size_t r = 0; r < scenarios.size(); ++r) {
      if (running[r]) running[r] = simulators[r].Next(&steps[r]);
      if (!running[r]) continue;
      any = true;
      Dataset& d = (*robots)[r];
      if (steps[r].scan) d.messages.push_back(proto::ToProto(0, *steps[r].scan));
      d.messages.push_back(proto::ToProto(0, steps[r].odometry));
      d.truth.push_back({steps[r].time, steps[r].true_pose});
    }
    // Every robot steps on one clock, so the robots still running stand at one time.
    for (size_t r = 0; r < scenarios.size(); ++r) {
      if (!running[r] || !steps[r].scan) continue;
      for (size_t o = 0; o < scenarios.size(); ++o) {
        if (o == r || !running[o]) continue;
        const Eigen::Vector2d z =
            sensor.Predict(steps[r].true_pose, steps[o].true_pose.translation(), nullptr, nullptr);
        if (z.x() > base->laser_physical_range_m ||
            std::abs(z.y()) > 0.5 * options.laser.field_of_view_rad) {
          continue;
        }
        (*robots)[r].robot_sightings.push_back({steps[r].time, static_cast<int>(o) + 1,
                                                z.x() + std::sqrt(noise(0, 0)) * gauss(rng),
                                                z.y() + std::sqrt(noise(1, 1)) * gauss(rng)});
      }
    }
  }
  for (Dataset& d : *robots) {
    d.duration_s = d.messages.back().time() - d.messages.front().time();
  }
  return core::Status::Ok();
}

}  // namespace rsp::clients
