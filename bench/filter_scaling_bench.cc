// Time per scan against the number of mapped landmarks, for each SLAM filter: the robot drives
// a 4 x 4 m loop in the middle of a generated world (landmarks on a 2 m grid, so every N sees
// the same ~10 landmarks per scan), with the whole world already in the map. Prints a table
// and each algorithm's ratio of the time at the largest N to the time at the smallest.
//
//   filter_scaling_bench [--sizes 100,1000,10000] [--laps 3] [--algorithms mpf,fastslam2]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/eval/experiment.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace {

using namespace rsp::core;
using Clock = std::chrono::steady_clock;

std::vector<std::string> Split(const std::string& list) {
  std::vector<std::string> items;
  std::stringstream stream(list);
  for (std::string item; std::getline(stream, item, ',');) items.push_back(item);
  return items;
}

struct World {
  sim::Scenario full;   // Every landmark: pre-loaded into the map.
  sim::Scenario local;  // Those the laser can reach from the loop: what the simulator casts at.
};

World MakeWorld(int landmarks, int laps) {
  World world;
  world.full = sim::GeneratedWorld(landmarks, 2.0, 7);
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  for (const auto& cylinder : world.full.world.cylinders) center += cylinder.center;
  center /= static_cast<double>(landmarks);
  center = (center / 2.0).array().round() * 2.0;  // On a lane crossing, between the rows.
  world.local = world.full;
  world.local.world.cylinders.clear();
  for (const auto& cylinder : world.full.world.cylinders) {
    if ((cylinder.center - center).lpNorm<Eigen::Infinity>() <
        2.0 + world.full.laser_physical_range_m + 1.0) {
      world.local.world.cylinders.push_back(cylinder);
    }
  }
  world.local.waypoints = {center + Eigen::Vector2d(-2, -2), center + Eigen::Vector2d(2, -2),
                           center + Eigen::Vector2d(2, 2), center + Eigen::Vector2d(-2, 2)};
  world.local.closed_loop = true;
  world.local.laps = laps;
  world.local.initial_pose = {center.x() - 2.0, center.y() - 2.0, 0.0};
  return world;
}

struct Row {
  double predict_ms = 0.0;  // Mean per odometry message.
  double scan_ms = 0.0;     // Mean per scan: extraction, association, update, maintenance.
  double cycle_ms = 0.0;    // One 10 Hz cycle: a scan and its ten odometry messages.
  int scans = 0;
  int landmarks = 0;
};

Row Run(const World& world, Algorithm algorithm, const std::vector<sim::SimulationStep>& steps) {
  PipelineOptions options = DefaultPipelineOptions(world.local);
  options.algorithm = algorithm;
  PoseEstimate initial;
  initial.pose = world.local.initial_pose;
  initial.covariance = Eigen::Matrix3d::Identity() * 1e-8;
  PipelineStages stages = MakePipelineStages(options, initial);
  // The whole world is mapped before the drive, each landmark seen once from the start.
  const RangeBearingModel sensor(options.laser.robot_T_sensor);
  for (const auto& cylinder : world.full.world.cylinders) {
    const Eigen::Vector2d z = sensor.Predict(initial.pose, cylinder.center, nullptr, nullptr);
    RangeBearing observation;
    observation.range = z.x();
    observation.bearing = z.y();
    observation.covariance = Eigen::Vector2d(1e-4, 1e-6).asDiagonal();
    stages.filter->AddLandmark(observation);
  }
  SlamPipeline pipeline(options, std::move(stages));
  Clock::duration predict{}, scan{};
  int odometry = 0, scans = 0;
  for (const auto& step : steps) {
    if (step.scan) {
      const auto start = Clock::now();
      pipeline.AddScan(*step.scan);
      scan += Clock::now() - start;
      ++scans;
    }
    const auto start = Clock::now();
    pipeline.AddOdometry(step.odometry);
    predict += Clock::now() - start;
    ++odometry;
  }
  Row row;
  // With scan_timing EXTRAPOLATE the scan's update runs inside AddScan; AddOdometry predicts.
  row.predict_ms = std::chrono::duration<double, std::milli>(predict).count() / odometry;
  row.scan_ms = std::chrono::duration<double, std::milli>(scan).count() / scans;
  row.cycle_ms = row.scan_ms + row.predict_ms * odometry / scans;
  row.scans = scans;
  row.landmarks = pipeline.Estimate().landmarks.size();
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  std::string sizes = "100,1000,10000", algorithms = "mpf,fastslam2";
  int laps = 3;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--sizes") sizes = argv[i + 1];
    else if (flag == "--algorithms") algorithms = argv[i + 1];
    else if (flag == "--laps") laps = std::atoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "usage: %s [--sizes 100,1000,10000] [--laps 3] [--algorithms mpf,fastslam2]\n", argv[0]);
      return 2;
    }
  }
  std::printf("%-10s %8s %8s %7s %12s %12s %12s %8s\n", "algorithm", "N", "mapped", "scans",
              "predict_ms", "scan_ms", "cycle_ms", "ratio");
  std::map<std::string, double> first_cycle;
  for (const std::string& size : Split(sizes)) {
    const World world = MakeWorld(std::stoi(size), laps);
    sim::Simulator simulator(world.local, sim::SimulatorOptions{}, 7);
    std::vector<sim::SimulationStep> steps;
    for (sim::SimulationStep step; simulator.Next(&step);) steps.push_back(step);
    for (const std::string& name : Split(algorithms)) {
      const auto algorithm = ParseAlgorithm(name);
      if (!algorithm) {
        std::fprintf(stderr, "unknown algorithm %s\n", name.c_str());
        return 2;
      }
      const Row row = Run(world, *algorithm, steps);
      if (!first_cycle.count(name)) first_cycle[name] = row.cycle_ms;
      std::printf("%-10s %8s %8d %7d %12.4f %12.4f %12.4f %8.2f\n", name.c_str(), size.c_str(),
                  row.landmarks, row.scans, row.predict_ms, row.scan_ms, row.cycle_ms,
                  row.cycle_ms / first_cycle[name]);
      std::fflush(stdout);
    }
  }
  return 0;
}
