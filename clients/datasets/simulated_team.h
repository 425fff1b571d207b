#ifndef RSP_CLIENTS_DATASETS_SIMULATED_TEAM_H_
#define RSP_CLIENTS_DATASETS_SIMULATED_TEAM_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "clients/datasets/dataset.h"
#include "core/pipeline/pipeline_options.h"

namespace rsp::clients {

// A team of simulated robots driving one scenario's loop, spread along it
// (core::SpreadAlongTheLoop), as datasets a team run streams like MRCLAM's.
struct SimulatedTeamOptions {
  std::string scenario = "case-study-one";  // core::ScenarioByName, a closed loop.
  int robots = 3;                           // 1 to kMaxRobots.
  uint64_t seed = 1;                        // Robot r's simulator runs with seed + r.
  std::optional<int> laps;                  // The scenario's own by default.
  static constexpr int kMaxRobots = 16;
};

// Each robot's odometry (Player position2d poses) and raw scans, its true poses (`truth`, every
// odometry tick), and its sightings of the others: the range and bearing from its laser to each
// other robot's centre at each of its scans, when within the laser device's physical range (a
// reflective marker it can see further than a post) and field of view, with the laser's
// observation noise (options.observation_noise); robots do not hide each other or the posts.
// Sighted robots are numbered 1 to N (robot r is r + 1), as MRCLAM's subjects.
// INVALID_ARGUMENT for an unknown scenario, one that is not a closed loop, or a robot count out
// of range.
core::Status SimulateTeam(const SimulatedTeamOptions& team, const core::PipelineOptions& options,
                          std::vector<Dataset>* robots);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_DATASETS_SIMULATED_TEAM_H_
