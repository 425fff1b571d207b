#ifndef RSP_CORE_SIM_SCENARIO_H_
#define RSP_CORE_SIM_SCENARIO_H_

#include <optional>
#include <string>
#include <vector>

#include "core/common/pose2.h"
#include "core/sensor/laser_options.h"
#include "core/sim/world.h"

namespace rsp::core {

// One simulated experiment: the world, the closed loop of waypoints the robot follows `laps`
// times, where it starts, and the laser as the SLAM side should configure it.
struct Scenario {
  std::string name;
  World world;
  std::vector<Eigen::Vector2d> waypoints;  // A closed loop; the robot starts at waypoints[0].
  bool closed_loop = true;                 // false: drive the polyline once, end to end.
  int laps = 1;
  Pose2 initial_pose;
  LaserOptions laser;                   // Usable range, noise and mounting for SLAM.
  double laser_physical_range_m = 4.0;  // What the simulated device can return at all.
};

// The paper's Case Study One: a 3 x 2 m area, ten 100 mm cylinders, the loop driven ten times;
// the Hokuyo URG with the paper's 1 m usable range.
Scenario CaseStudyOne();

// Case Study One inside the lab's walls, with two boxes: the paper's main error source.
Scenario CaseStudyOneWithWalls();

// Adds the four sides of a square box (not a landmark) to the world.
void AddBox(World* world, const Eigen::Vector2d& center, double side);

// The paper's larger lab: a 4 x 4 m loop driven five times among ten cylinders.
Scenario FourByFourLoop();

// A generated world of `landmarks` cylinders on a jittered grid (spacing in metres), driven
// once along a lawnmower path between the rows; for scaling runs.
Scenario GeneratedWorld(int landmarks, double spacing_m, uint64_t seed);

// `robots` copies of a closed-loop scenario for a team, robot r starting r / robots of the way
// around the loop (robot 0 at its start), driving the same way; each named "<name>-robotN"
// (N = r + 1).
std::vector<Scenario> SpreadAlongTheLoop(const Scenario& base, int robots);

// "case-study-one", "case-study-one-walls", "loop-4x4" or "generated-N" (N landmarks, 2 m spacing,
// seeded by `seed`).
std::optional<Scenario> ScenarioByName(const std::string& name, uint64_t seed);

}  // namespace rsp::core

#endif  // RSP_CORE_SIM_SCENARIO_H_
