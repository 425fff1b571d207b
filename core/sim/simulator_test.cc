#include "core/sim/simulator.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

namespace rsp::core {
namespace {

TEST(CastRayTest, HitsCylinderAtItsSurfaceAndWallsAtTheirPlane) {
  World world;
  world.cylinders = {{{2.0, 0.0}, 0.5}};
  world.walls = {{{5.0, -1.0}, {5.0, 1.0}}};
  EXPECT_NEAR(CastRay(world, {0, 0}, {1, 0}, 10.0), 1.5, 1e-12);
  EXPECT_NEAR(CastRay(world, {0, 0.9}, {1, 0}, 10.0), 5.0, 1e-12);
  EXPECT_DOUBLE_EQ(CastRay(world, {0, 0}, {-1, 0}, 10.0), 10.0);
}

TEST(SimulatorTest, SameSeedGivesTheSameRunAndAnotherSeedDoesNot) {
  const Scenario scenario = CaseStudyOne();
  Simulator a(scenario, {}, 42), b(scenario, {}, 42), c(scenario, {}, 43);
  SimulationStep sa, sb, sc;
  bool differs = false;
  for (int k = 0; k < 2000; ++k) {
    ASSERT_TRUE(a.Next(&sa) && b.Next(&sb) && c.Next(&sc));
    ASSERT_EQ(sa.odometry.pose.vector(), sb.odometry.pose.vector());
    ASSERT_EQ(sa.scan.has_value(), sb.scan.has_value());
    if (sa.scan) {
      ASSERT_EQ(sa.scan->ranges, sb.scan->ranges);
    }
    differs = differs || sa.odometry.pose.vector() != sc.odometry.pose.vector();
  }
  EXPECT_TRUE(differs);
}

TEST(SimulatorTest, DrivesThePapersLoopWithinItsSpeedAndTurnRateAtItsSensorRates) {
  const Scenario scenario = CaseStudyOne();
  const SimulatorOptions options;
  Simulator simulator(scenario, options, 1);
  SimulationStep step, previous;
  int ticks = 0, scans = 0;
  double max_speed = 0.0, max_turn = 0.0;
  Eigen::AlignedBox2d box;
  while (simulator.Next(&step)) {
    if (ticks > 0) {
      const double dt = step.time - previous.time;
      EXPECT_NEAR(dt, 0.01, 1e-9);
      max_speed = std::max(
          max_speed, (step.true_pose.translation() - previous.true_pose.translation()).norm() / dt);
      max_turn = std::max(
          max_turn, std::abs(WrapAngle(step.true_pose.theta - previous.true_pose.theta)) / dt);
    }
    if (step.scan) {
      ++scans;
      EXPECT_EQ(step.scan->ranges.size(), 513u);
      EXPECT_LE(step.scan->time, step.time);
      EXPECT_GT(step.scan->time, step.time - 0.01);
    }
    box.extend(step.true_pose.translation());
    previous = step;
    ++ticks;
  }
  EXPECT_LE(max_speed, options.speed_mps + 1e-9);
  EXPECT_LE(max_turn, options.max_turn_rate_rad_s + 1e-9);
  EXPECT_NEAR(static_cast<double>(ticks) / scans, 10.0, 0.01);
  // Ten laps of a loop inside the 3 x 2 m area, ending where it began.
  EXPECT_GE(box.min().x(), 0.0);
  EXPECT_LE(box.max().x(), 3.0);
  EXPECT_GE(box.min().y(), 0.0);
  EXPECT_LE(box.max().y(), 2.0);
  EXPECT_GT(step.time, 300.0);
  EXPECT_LT((step.true_pose.translation() - scenario.initial_pose.translation()).norm(), 0.1);
}

TEST(ScenarioTest, NamesResolveAndGeneratedWorldsHaveTheirLandmarkCount) {
  EXPECT_EQ(ScenarioByName("case-study-one", 1)->world.cylinders.size(), 10u);
  EXPECT_EQ(ScenarioByName("loop-4x4", 1)->laps, 5);
  EXPECT_EQ(ScenarioByName("generated-250", 1)->world.cylinders.size(), 250u);
  EXPECT_FALSE(ScenarioByName("generated-x", 1).has_value());
  EXPECT_FALSE(ScenarioByName("nowhere", 1).has_value());
}

// Case Study One's loop (6 m) shared by three robots: 2 m apart along it, each driving it the
// same way round, robot 0 from the loop's own start.
TEST(ScenarioTest, ATeamIsSpreadEvenlyAlongTheLoop) {
  const std::vector<Scenario> team = SpreadAlongTheLoop(CaseStudyOne(), 3);
  ASSERT_EQ(team.size(), 3u);
  EXPECT_EQ(team[0].waypoints, CaseStudyOne().waypoints);
  EXPECT_EQ(team[1].name, "case-study-one-robot2");
  // 2 m from (0.5, 0.5): along the 2 m first leg to its end, (2.5, 0.5), facing up the next.
  EXPECT_NEAR(team[1].initial_pose.x, 2.5, 1e-12);
  EXPECT_NEAR(team[1].initial_pose.y, 0.5, 1e-12);
  EXPECT_NEAR(team[1].initial_pose.theta, kPi / 2, 1e-12);
  // 4 m: 1 m up the right side and 1 m back along the top, heading -x.
  EXPECT_NEAR(team[2].initial_pose.x, 1.5, 1e-12);
  EXPECT_NEAR(team[2].initial_pose.y, 1.5, 1e-12);
  EXPECT_NEAR(std::abs(team[2].initial_pose.theta), kPi, 1e-12);
  // Robots 0 and 1 start at a corner (the loop's four), robot 2 mid-leg (one more).
  const size_t corners[3] = {4, 4, 5};
  for (size_t r = 0; r < team.size(); ++r) {
    const Scenario& robot = team[r];
    ASSERT_EQ(robot.waypoints.size(), corners[r]) << robot.name;
    double length = 0.0;
    for (size_t k = 0; k < robot.waypoints.size(); ++k) {
      length += (robot.waypoints[(k + 1) % robot.waypoints.size()] - robot.waypoints[k]).norm();
    }
    EXPECT_NEAR(length, 6.0, 1e-12) << robot.name;  // The same loop.
  }
}

}  // namespace
}  // namespace rsp::core
