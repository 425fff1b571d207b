#include "core/sim/scenario.h"

#include <cmath>
#include <random>

#include "core/filter/random.h"

namespace rsp::core {
namespace {

Cylinder Post(double x, double y, double diameter = 0.1) { return {{x, y}, 0.5 * diameter}; }

}  // namespace

Scenario CaseStudyOne() {
  Scenario scenario;
  scenario.name = "case-study-one";
  scenario.world.cylinders = {Post(0.8, 0.15), Post(1.6, 0.2), Post(2.4, 0.15), Post(2.85, 1.0),
                              Post(2.3, 1.85), Post(1.4, 1.8), Post(0.6, 1.85), Post(0.15, 1.0),
                              Post(1.1, 1.0),  Post(1.9, 1.0)};
  scenario.waypoints = {{0.5, 0.5}, {2.5, 0.5}, {2.5, 1.5}, {0.5, 1.5}};
  scenario.laps = 10;
  scenario.initial_pose = {0.5, 0.5, 0.0};
  scenario.laser.max_range_m = 1.0;
  scenario.laser.range_sigma_m = 0.01;
  scenario.laser.robot_T_sensor = {0.1, 0.0, 0.0};
  return scenario;
}

void AddBox(World* world, const Eigen::Vector2d& center, double side) {
  const double h = 0.5 * side;
  const Eigen::Vector2d corners[] = {
      center + Eigen::Vector2d(-h, -h), center + Eigen::Vector2d(h, -h),
      center + Eigen::Vector2d(h, h), center + Eigen::Vector2d(-h, h)};
  for (int k = 0; k < 4; ++k) world->walls.push_back({corners[k], corners[(k + 1) % 4]});
}

Scenario CaseStudyOneWithWalls() {
  Scenario scenario = CaseStudyOne();
  scenario.name = "case-study-one-walls";
  // The lab's walls just outside the 3 x 2 m area, and two boxes: things a laser sees that are
  // not cylinders.
  const Eigen::Vector2d corners[] = {{-0.25, -0.25}, {3.25, -0.25}, {3.25, 2.25}, {-0.25, 2.25}};
  for (int k = 0; k < 4; ++k) scenario.world.walls.push_back({corners[k], corners[(k + 1) % 4]});
  AddBox(&scenario.world, {1.5, 1.15}, 0.3);
  AddBox(&scenario.world, {3.0, 0.2}, 0.25);
  return scenario;
}

std::vector<Scenario> SpreadAlongTheLoop(const Scenario& base, int robots) {
  const auto& w = base.waypoints;
  const size_t n = w.size();
  std::vector<double> cumulative = {0.0};  // Up to waypoint k, the loop closed.
  for (size_t k = 0; k < n; ++k)
    cumulative.push_back(cumulative.back() + (w[(k + 1) % n] - w[k]).norm());
  std::vector<Scenario> team;
  for (int r = 0; r < robots; ++r) {
    const double s = cumulative.back() * r / robots;
    size_t k = 0;
    while (k + 1 < n && cumulative[k + 1] <= s) ++k;
    const Eigen::Vector2d direction = (w[(k + 1) % n] - w[k]).normalized();
    const Eigen::Vector2d first = w[k] + (s - cumulative[k]) * direction;
    Scenario scenario = base;
    scenario.name = base.name + "-robot" + std::to_string(r + 1);
    scenario.waypoints = {first};
    for (size_t j = 1; j <= n; ++j) {
      const Eigen::Vector2d& next = w[(k + j) % n];
      if ((next - first).norm() > 1e-9) scenario.waypoints.push_back(next);
    }
    scenario.initial_pose = {first.x(), first.y(), std::atan2(direction.y(), direction.x())};
    team.push_back(std::move(scenario));
  }
  return team;
}

Scenario FourByFourLoop() {
  Scenario scenario;
  scenario.name = "loop-4x4";
  scenario.world.cylinders = {Post(1.0, 0.1), Post(2.5, 0.1), Post(3.0, 1.0), Post(3.9, 2.0),
                              Post(3.9, 3.6), Post(2.0, 3.9), Post(0.9, 3.0), Post(0.1, 2.0),
                              Post(1.5, 1.5), Post(2.5, 2.5)};
  scenario.waypoints = {{0.6, 0.6}, {3.4, 0.6}, {3.4, 3.4}, {0.6, 3.4}};
  scenario.laps = 5;
  scenario.initial_pose = {0.6, 0.6, 0.0};
  scenario.laser.max_range_m = 1.5;
  scenario.laser.range_sigma_m = 0.01;
  scenario.laser.robot_T_sensor = {0.1, 0.0, 0.0};
  return scenario;
}

Scenario GeneratedWorld(int landmarks, double spacing_m, uint64_t seed) {
  Scenario scenario;
  scenario.name = "generated-" + std::to_string(landmarks);
  std::mt19937_64 rng(seed);
  // The project's own uniform draw: the same world from the same seed with every library.
  auto jitter = [&](std::mt19937_64& random) {
    return spacing_m * (0.5 * Uniform01(random) - 0.25);
  };
  const int columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(landmarks))));
  for (int k = 0; k < landmarks; ++k) {
    const double x = spacing_m * (k % columns + 0.5) + jitter(rng);
    const double y = spacing_m * (k / columns + 0.5) + jitter(rng);
    scenario.world.cylinders.push_back(Post(x, y));
  }
  // Lawnmower: along each lane between landmark rows, alternating direction.
  const int rows = (landmarks + columns - 1) / columns;
  const double length = spacing_m * columns;
  for (int lane = 0; lane <= rows; ++lane) {
    const double y = spacing_m * lane;
    const bool forward = lane % 2 == 0;
    scenario.waypoints.emplace_back(forward ? 0.0 : length, y);
    scenario.waypoints.emplace_back(forward ? length : 0.0, y);
  }
  scenario.closed_loop = false;
  scenario.laps = 1;
  scenario.initial_pose = {0.0, 0.0, 0.0};
  scenario.laser.max_range_m = 2.0 * spacing_m;
  scenario.laser.range_sigma_m = 0.01;
  scenario.laser.robot_T_sensor = {0.1, 0.0, 0.0};
  scenario.laser_physical_range_m = 4.0 * spacing_m;
  return scenario;
}

std::optional<Scenario> ScenarioByName(const std::string& name, uint64_t seed) {
  if (name == "case-study-one") return CaseStudyOne();
  if (name == "case-study-one-walls") return CaseStudyOneWithWalls();
  if (name == "loop-4x4") return FourByFourLoop();
  const std::string prefix = "generated-";
  if (name.rfind(prefix, 0) == 0) {
    try {
      const int landmarks = std::stoi(name.substr(prefix.size()));
      if (landmarks > 0) return GeneratedWorld(landmarks, 2.0, seed);
    } catch (const std::exception&) {
    }
  }
  return std::nullopt;
}

}  // namespace rsp::core
