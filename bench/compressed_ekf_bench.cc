// The compressed EKF against the full EKF: time per 10 Hz cycle (a scan and its odometry, the
// global update included when it falls in the cycle) and memory against the number of mapped
// landmarks, side by side in one run. The worlds are case_study_two_bench's at the same density
// (landmarks on a 2 m grid, the laser's 4 m range, the whole world mapped before the drive):
//   loop      the 4 x 4 m loop in the middle of the world, twice (the robot never leaves one area);
//   crossing  a straight 40 m drive along a lane through the middle (a new area every few metres).
//
// Flat out by default; with --real-time each input waits for its time in the data (10 Hz scans,
// 100 Hz odometry), as a session's would, and a cycle's time is still only the filter's: the
// compressed EKF's global update runs in the background meanwhile.
//
//   compressed_ekf_bench [--sizes 1000,2000,5000,10000,20000] [--routes loop,crossing]
//                        [--full-max-n 5000] [--area-radius M] [--real-time]
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "core/filter/compressed_ekf.h"
#include "core/pipeline/pipeline_stages.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace {

using namespace rsp::core;
using Clock = std::chrono::steady_clock;

struct MappedWorld {
  Scenario full;   // Every landmark: mapped before the drive.
  Scenario local;  // Those the laser can reach from the route: what the simulator casts at.
};

MappedWorld MakeWorld(int landmarks, const std::string& route) {
  MappedWorld world;
  world.full = GeneratedWorld(landmarks, 2.0, 7);
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  for (const auto& cylinder : world.full.world.cylinders) center += cylinder.center;
  center /= static_cast<double>(landmarks);
  center = (center / 2.0).array().round() * 2.0;  // On a lane crossing, between the rows.
  world.local = world.full;
  if (route == "loop") {
    world.local.waypoints = {center + Eigen::Vector2d(-2, -2), center + Eigen::Vector2d(2, -2),
                             center + Eigen::Vector2d(2, 2), center + Eigen::Vector2d(-2, 2)};
    world.local.closed_loop = true;
    world.local.laps = 2;
  } else {
    world.local.waypoints = {center + Eigen::Vector2d(-20, 0), center + Eigen::Vector2d(20, 0)};
    world.local.closed_loop = false;
    world.local.laps = 1;
  }
  const Eigen::Vector2d start = world.local.waypoints.front();
  const Eigen::Vector2d towards = world.local.waypoints[1] - start;
  world.local.initial_pose = {start.x(), start.y(), std::atan2(towards.y(), towards.x())};
  // The cylinders within the device's range of the route (its bounding box, widened).
  Eigen::Vector2d low = start, high = start;
  for (const auto& w : world.local.waypoints) {
    low = low.cwiseMin(w);
    high = high.cwiseMax(w);
  }
  const double margin = world.full.laser_physical_range_m + 1.0;
  world.local.world.cylinders.clear();
  for (const auto& cylinder : world.full.world.cylinders) {
    if ((cylinder.center.array() > low.array() - margin).all() &&
        (cylinder.center.array() < high.array() + margin).all()) {
      world.local.world.cylinders.push_back(cylinder);
    }
  }
  return world;
}

struct Row {
  double median_ms = 0.0, p99_ms = 0.0, max_ms = 0.0, mean_ms = 0.0;
  int cycles = 0;
  int64_t global_updates = 0;
  int landmarks = 0;
  double filter_mb = 0.0;
  double resident_mb = 0.0;
};

double ResidentMb() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * static_cast<double>(sysconf(_SC_PAGESIZE)) / 1e6;
}

// A pipeline whose map already holds the whole world (reserved once: no growth during the run).
std::unique_ptr<SlamPipeline> MappedPipeline(const MappedWorld& world, bool compressed,
                                             double area_radius_m) {
  PipelineOptions options = DefaultPipelineOptions(world.local);
  options.algorithm = Algorithm::kEkf;
  options.ekf.compressed.enabled = compressed;
  options.ekf.compressed.area_radius_m = area_radius_m;
  const PoseEstimate initial{world.local.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  PipelineStages stages = MakePipelineStages(options, initial);
  std::vector<LandmarkEstimate> map;
  for (const auto& cylinder : world.full.world.cylinders) {
    LandmarkEstimate landmark;
    landmark.id = static_cast<int64_t>(map.size()) + 1;
    landmark.position = cylinder.center;
    landmark.covariance = Eigen::Matrix2d::Identity() * 1e-4;
    landmark.sightings = 1;
    map.push_back(landmark);
  }
  if (!stages.filter->SeedLandmarks(map).ok()) std::abort();
  return std::make_unique<SlamPipeline>(options, std::move(stages));
}

Row Run(const MappedWorld& world, bool compressed, double area_radius_m,
        const std::vector<SimulationStep>& steps, bool real_time) {
  const std::unique_ptr<SlamPipeline> mapped = MappedPipeline(world, compressed, area_radius_m);
  SlamPipeline& pipeline = *mapped;
  std::vector<double> cycles;
  double cycle_ms = -1.0;  // Until the first scan.
  const auto begin = Clock::now();
  for (const auto& step : steps) {
    if (real_time) {
      std::this_thread::sleep_until(
          begin + std::chrono::duration_cast<Clock::duration>(
                      std::chrono::duration<double>(step.time - steps.front().time)));
    }
    if (step.scan) {
      if (cycle_ms >= 0.0) cycles.push_back(cycle_ms);
      const auto start = Clock::now();
      (void)pipeline.AddScan(*step.scan);
      cycle_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    }
    const auto start = Clock::now();
    (void)pipeline.AddOdometry(step.odometry);
    if (cycle_ms >= 0.0) {
      cycle_ms += std::chrono::duration<double, std::milli>(Clock::now() - start).count();
    }
  }
  if (cycle_ms >= 0.0) cycles.push_back(cycle_ms);
  Row row;
  row.resident_mb = ResidentMb();
  row.cycles = static_cast<int>(cycles.size());
  std::vector<double> sorted = cycles;
  std::sort(sorted.begin(), sorted.end());
  row.median_ms = sorted[sorted.size() / 2];
  row.p99_ms = sorted[std::min(sorted.size() - 1, sorted.size() * 99 / 100)];
  row.max_ms = sorted.back();
  double sum = 0.0;
  for (const double c : cycles) sum += c;
  row.mean_ms = sum / static_cast<double>(cycles.size());
  row.filter_mb = pipeline.filter_memory_bytes() / 1e6;
  row.landmarks = pipeline.filter().landmark_count();
  if (const auto* c = dynamic_cast<const CompressedEkf*>(&pipeline.filter())) {
    row.global_updates = c->global_updates();
  }
  return row;
}

// The full and the compressed EKF on the first `scans` scans, then both finished (the
// compressed one's global update): the largest difference, relative to the largest entry, of
// the pose, every landmark's mean and covariance, and `samples` random entries of the whole
// covariance (the full one, n x n, is not copied).
void CheckEqual(const MappedWorld& world, double area_radius_m,
                const std::vector<SimulationStep>& steps, int scans, int samples) {
  const auto full = MappedPipeline(world, false, area_radius_m);
  const auto compressed = MappedPipeline(world, true, area_radius_m);
  int seen = 0;
  const auto start = Clock::now();
  for (const auto& step : steps) {
    if (step.scan && ++seen > scans) break;
    for (SlamPipeline* pipeline : {full.get(), compressed.get()}) {
      if (step.scan) (void)pipeline->AddScan(*step.scan);
      (void)pipeline->AddOdometry(step.odometry);
    }
  }
  full->Finish();
  compressed->Finish();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const auto relative = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
    return (a - b).cwiseAbs().maxCoeff() / std::max(1e-300, b.cwiseAbs().maxCoeff());
  };
  const SlamEstimate a = compressed->Estimate(), b = full->Estimate();
  double pose = std::max(relative(a.pose.pose.vector(), b.pose.pose.vector()),
                         relative(a.pose.covariance, b.pose.covariance));
  double means = 0.0, marginals = 0.0;
  int other_ids = 0;  // Landmarks that are not the same one in both maps.
  for (size_t k = 0; k < b.landmarks.size() && k < a.landmarks.size(); ++k) {
    other_ids += a.landmarks[k].id != b.landmarks[k].id;
    means = std::max(means, (a.landmarks[k].position - b.landmarks[k].position).norm());
    marginals = std::max(marginals, relative(a.landmarks[k].covariance, b.landmarks[k].covariance));
  }
  const auto& e = dynamic_cast<const EkfSlam&>(full->filter());
  const auto& c = dynamic_cast<const CompressedEkf&>(compressed->filter()).whole();
  std::mt19937_64 random(1);
  std::uniform_int_distribution<int> row(0, static_cast<int>(e.state().size()) - 1);
  std::vector<int> rows;
  for (int k = 0; k < samples; ++k) rows.push_back(row(random));
  const double entries = relative(c.CovarianceOf(rows), e.CovarianceOf(rows));
  std::printf(
      "equality after %d scans (%.0f s), %zu landmarks (compressed %zu, %d with another id), "
      "%lld global updates: pose %.2e, largest landmark mean difference %.2e m, landmark "
      "covariances %.2e, %d x %d random covariance entries %.2e (relative to the largest "
      "entry)\n",
      std::min(seen, scans), seconds, b.landmarks.size(), a.landmarks.size(), other_ids,
      static_cast<long long>(
          dynamic_cast<const CompressedEkf&>(compressed->filter()).global_updates()),
      pose, means, marginals, samples, samples, entries);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes = {1000, 2000, 5000, 10000, 20000};
  std::vector<std::string> routes = {"loop", "crossing"};
  int full_max_n = 5000;
  double area_radius_m = 0.0;
  int check_scans = 0;
  bool real_time = false;
  CLI::App app("Time per cycle and memory against map size: the full EKF beside the compressed.");
  app.add_option("--sizes", sizes, "comma-separated N")->delimiter(',')->capture_default_str();
  app.add_option("--routes", routes, "loop (one area), crossing (areas left)")
      ->delimiter(',')
      ->check(CLI::IsMember({"loop", "crossing"}))
      ->capture_default_str();
  app.add_option("--full-max-n", full_max_n, "largest N the full EKF runs")->capture_default_str();
  app.add_option("--area-radius", area_radius_m, "ekf.compressed.area_radius_m (0: default)")
      ->capture_default_str();
  app.add_option("--check-equal", check_scans,
                 "instead: both filters on this many scans of each route and size, compared")
      ->capture_default_str();
  app.add_flag("--real-time", real_time, "each input at its time in the data, not flat out");
  CLI11_PARSE(app, argc, argv);
  if (check_scans > 0) {
    for (const std::string& route : routes) {
      for (const int n : sizes) {
        const MappedWorld world = MakeWorld(n, route);
        Simulator simulator(world.local, {}, 1);
        std::vector<SimulationStep> steps;
        for (SimulationStep step; simulator.Next(&step);) steps.push_back(step);
        CheckEqual(world, area_radius_m, steps, check_scans, 300);
      }
    }
    return 0;
  }

  std::printf("%-9s %6s %-10s %7s %9s %9s %9s %9s %7s %10s %10s\n", "route", "N", "filter",
              "cycles", "median", "p99", "max", "mean", "global", "filter MB", "RSS MB");
  for (const std::string& route : routes) {
    for (const int n : sizes) {
      const MappedWorld world = MakeWorld(n, route);
      Simulator simulator(world.local, {}, 1);
      std::vector<SimulationStep> steps;
      for (SimulationStep step; simulator.Next(&step);) steps.push_back(step);
      for (const bool compressed : {false, true}) {
        if (!compressed && n > full_max_n) continue;
        const Row row = Run(world, compressed, area_radius_m, steps, real_time);
        std::printf("%-9s %6d %-10s %7d %9.3f %9.3f %9.3f %9.3f %7lld %10.1f %10.1f\n",
                    route.c_str(), row.landmarks, compressed ? "compressed" : "full", row.cycles,
                    row.median_ms, row.p99_ms, row.max_ms, row.mean_ms,
                    static_cast<long long>(row.global_updates), row.filter_mb, row.resident_mb);
        std::fflush(stdout);
      }
    }
  }
  std::printf(
      "\ncycle: one scan and the odometry after it, ms (the global update included where it "
      "falls, %s);\nglobal: the compressed EKF's global updates; filter MB: memory_bytes(); RSS: "
      "the "
      "process after the run.\n",
      real_time ? "inputs at their times: its background pass runs between them" : "flat out");
  return 0;
}
