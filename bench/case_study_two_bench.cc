// Time per scan against the number of mapped landmarks, for each SLAM filter: the robot drives
// a 4 x 4 m loop in the middle of a generated world (landmarks on a 2 m grid, so every N sees
// the same ~10 landmarks per scan), with the whole world already in the map. Prints a table
// and each algorithm's ratio of the time at the largest N to the time at the smallest.
//
//   filter_scaling_bench [--sizes 100,1000,10000] [--laps 3] [--algorithms mpf,fastslam2]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "server/session/session.h"

namespace {

using namespace rsp::core;
using Clock = std::chrono::steady_clock;

std::vector<std::string> Split(const std::string& list) {
  std::vector<std::string> items;
  std::stringstream stream(list);
  for (std::string item; std::getline(stream, item, ',');) items.push_back(item);
  return items;
}

struct MappedWorld {
  Scenario full;   // Every landmark: pre-loaded into the map.
  Scenario local;  // Those the laser can reach from the loop: what the simulator casts at.
};

MappedWorld MakeWorld(int landmarks, int laps) {
  MappedWorld world;
  world.full = GeneratedWorld(landmarks, 2.0, 7);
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
  double predict_ms = 0.0;  // Mean per odometry message (prediction stage).
  double update_ms = 0.0;   // Mean per scan, the update stage alone.
  double scan_ms = 0.0;     // Mean per scan: extraction, association, update, maintenance.
  double cycle_ms = 0.0;    // One 10 Hz cycle: a scan and its ten odometry messages.
  int scans = 0;
  int landmarks = 0;
  double memory_mb = 0.0;
};

PoseEstimate InitialPose(const MappedWorld& world) {
  return {world.local.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
}

// A pipeline whose map already holds the whole world.
std::unique_ptr<SlamPipeline> MappedPipeline(const MappedWorld& world, Algorithm algorithm) {
  PipelineOptions options = DefaultPipelineOptions(world.local);
  options.algorithm = algorithm;
  const PoseEstimate initial = InitialPose(world);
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
  return std::make_unique<SlamPipeline>(options, std::move(stages));
}

Row Run(const MappedWorld& world, Algorithm algorithm, const std::vector<SimulationStep>& steps) {
  const std::unique_ptr<SlamPipeline> mapped = MappedPipeline(world, algorithm);
  SlamPipeline& pipeline = *mapped;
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
  const StageTimes& times = pipeline.stage_times();
  row.predict_ms = 1e3 * times.prediction.mean_s();
  row.update_ms = 1e3 * times.update.mean_s();
  row.scan_ms = std::chrono::duration<double, std::milli>(scan).count() / scans;
  row.cycle_ms = row.scan_ms + std::chrono::duration<double, std::milli>(predict).count() / scans;
  row.scans = scans;
  row.landmarks = static_cast<int>(pipeline.Estimate().landmarks.size());
  row.memory_mb = pipeline.filter_memory_bytes() / 1e6;
  return row;
}

// The same drive through a server::Session (its worker, publishing to one watcher that keeps
// up): the worker's mean time per odometry message and per scan, publishing included.
struct SessionRow {
  double odometry_us = 0.0;
  double scan_ms = 0.0;
};

// Signals when the input with a given sequence has been handled.
class Progress : public rsp::server::OutcomeSink {
 public:
  void OnOutcome(const rsp::server::InputOutcome& outcome) override {
    std::lock_guard<std::mutex> lock(mutex_);
    last_ = outcome.sequence;
    changed_.notify_all();
  }
  void OnQueueSpace() override {}
  void WaitFor(uint64_t sequence) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return last_ >= sequence; });
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  uint64_t last_ = 0;
};

// Mean seconds per input between two readings of a worker's stage time.
double MeanBetween(const StageTime& before, const StageTime& after) {
  const int64_t count = after.count - before.count;
  return count > 0 ? (after.total_s - before.total_s) / static_cast<double>(count) : 0.0;
}

SessionRow RunThroughSession(const MappedWorld& world, Algorithm algorithm,
                             const std::vector<SimulationStep>& steps) {
  rsp::server::SessionLimits limits;
  limits.input_queue_capacity = static_cast<int>(2 * steps.size() + 16);
  auto session = rsp::server::Session::Create("bench", MappedPipeline(world, algorithm),
                                              InitialPose(world), limits);
  auto watcher = session->AddWatcher(nullptr);
  std::atomic<bool> done{false};
  std::thread drain([&] {
    while (!done) {
      while (watcher->TryPop(false)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  // The first second is left out: its first publish carries the whole pre-loaded map.
  auto progress = std::make_shared<Progress>();
  uint64_t sequence = 0;
  size_t k = 0;
  for (; k < steps.size() && steps[k].time < 1.0; ++k) {
    if (steps[k].scan) session->Enqueue({"bench", ++sequence, {}, *steps[k].scan, 0, {}}, progress);
    session->Enqueue({"bench", ++sequence, {}, steps[k].odometry, 0, {}}, progress);
  }
  progress->WaitFor(sequence);
  const rsp::server::SessionStats warm = session->Stats();
  for (; k < steps.size(); ++k) {
    if (steps[k].scan) session->Enqueue({"bench", ++sequence, {}, *steps[k].scan, 0, {}}, nullptr);
    session->Enqueue({"bench", ++sequence, {}, steps[k].odometry, 0, {}}, nullptr);
  }
  session->Close();
  done = true;
  drain.join();
  const rsp::server::SessionStats stats = session->Stats();
  return {1e6 * MeanBetween(warm.worker_odometry, stats.worker_odometry),
          1e3 * MeanBetween(warm.worker_scan, stats.worker_scan)};
}

}  // namespace

// Least-squares slope of log(cycle) against log(N).
double LogLogSlope(const std::vector<std::pair<double, double>>& points) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& [n, t] : points) {
    const double x = std::log(n), y = std::log(t);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  const double k = static_cast<double>(points.size());
  return (k * sxy - sx * sy) / (k * sxx - sx * sx);
}

int main(int argc, char** argv) {
  std::string sizes = "10,30,100,300,1000,3000,5000,10000", algorithms = "ekf,mpf,fastslam2";
  int laps = 1, ekf_max_n = 5000, repeats = 3;
  bool session = true;
  CLI::App app("Time per scan against the number of mapped landmarks, per SLAM filter.",
               "case_study_two_bench");
  app.add_option("--sizes", sizes, "comma-separated N")->capture_default_str();
  app.add_option("--algorithms", algorithms, "comma-separated: ekf, mpf, fastslam2, smoother")
      ->capture_default_str();
  app.add_option("--laps", laps, "laps of the loop")->check(rsp::common::kPositive);
  app.add_option("--ekf-max-n", ekf_max_n, "largest N the EKF runs")->capture_default_str();
  app.add_option("--repeats", repeats, "best of this many runs (short ones)")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--session", session, "also through a server::Session (1) or not (0)")
      ->capture_default_str();
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  std::printf("%-10s %7s %7s %6s %11s %11s %11s %11s %10s %7s\n", "algorithm", "N", "mapped",
              "scans", "predict_ms", "update_ms", "scan_ms", "cycle_ms", "memory_MB", "ratio");
  std::map<std::string, double> first_cycle;
  std::map<std::string, std::vector<std::pair<double, double>>> fit;
  std::map<std::string, Row> at_ten;
  struct SessionLine {
    std::string name;
    int n;
    SessionRow row;
  };
  std::vector<SessionLine> through_session;
  for (const std::string& size : Split(sizes)) {
    const int n = std::stoi(size);
    const MappedWorld world = MakeWorld(n, laps);
    Simulator simulator(world.local, SimulatorOptions{}, 7);
    std::vector<SimulationStep> steps;
    for (SimulationStep step; simulator.Next(&step);) steps.push_back(step);
    for (const std::string& name : Split(algorithms)) {
      const auto algorithm = ParseAlgorithm(name);
      if (!algorithm) {
        std::fprintf(stderr, "unknown algorithm %s\n", name.c_str());
        return 2;
      }
      if (*algorithm == Algorithm::kEkf && n > ekf_max_n) continue;
      // The fastest of `repeats` runs (this is a shared VM), but long runs only once.
      Row row = Run(world, *algorithm, steps);
      for (int r = 1; r < repeats && row.cycle_ms * row.scans < 5000.0; ++r) {
        const Row again = Run(world, *algorithm, steps);
        if (again.cycle_ms < row.cycle_ms) row = again;
      }
      if (!first_cycle.count(name)) first_cycle[name] = row.cycle_ms;
      fit[name].emplace_back(n, row.cycle_ms);
      if (n == 10) at_ten[name] = row;
      std::printf("%-10s %7d %7d %6d %11.4f %11.4f %11.4f %11.4f %10.2f %7.2f\n", name.c_str(), n,
                  row.landmarks, row.scans, row.predict_ms, row.update_ms, row.scan_ms,
                  row.cycle_ms, row.memory_mb, row.cycle_ms / first_cycle[name]);
      std::fflush(stdout);
      if (session) {
        SessionRow best = RunThroughSession(world, *algorithm, steps);
        for (int r = 1; r < repeats && best.scan_ms * row.scans < 5000.0; ++r) {
          const SessionRow again = RunThroughSession(world, *algorithm, steps);
          best.odometry_us = std::min(best.odometry_us, again.odometry_us);
          best.scan_ms = std::min(best.scan_ms, again.scan_ms);
        }
        through_session.push_back({name, n, best});
      }
    }
  }
  if (!through_session.empty()) {
    std::printf("\nthrough a Session (worker time per input, publishing to one watcher)\n");
    std::printf("%-10s %7s %14s %9s %11s %9s\n", "algorithm", "N", "odometry_us", "ratio",
                "scan_ms", "ratio");
    std::map<std::string, SessionRow> smallest;
    for (const auto& line : through_session) {
      if (!smallest.count(line.name)) smallest[line.name] = line.row;
      std::printf("%-10s %7d %14.3f %9.2f %11.4f %9.2f\n", line.name.c_str(), line.n,
                  line.row.odometry_us, line.row.odometry_us / smallest[line.name].odometry_us,
                  line.row.scan_ms, line.row.scan_ms / smallest[line.name].scan_ms);
    }
  }
  std::printf("\nlog-log fit of cycle time against N (the paper: EKF 1.94, MPF 0.29)\n");
  for (const auto& [name, points] : fit) {
    if (points.size() < 2) continue;
    std::printf("  %-10s O(N^%.2f) over N = %.0f..%.0f", name.c_str(), LogLogSlope(points),
                points.front().first, points.back().first);
    // Above N = 1000 fixed per-scan costs no longer hide the growth.
    std::vector<std::pair<double, double>> large;
    for (const auto& point : points) {
      if (point.first >= 1000) large.push_back(point);
    }
    if (large.size() >= 2) {
      std::printf(", O(N^%.2f) over N = %.0f..%.0f", LogLogSlope(large), large.front().first,
                  large.back().first);
    }
    std::printf("\n");
  }
  if (!at_ten.empty()) {
    std::printf(
        "\nFig. 16, mean time with 10 landmarks (paper, Pentium 4 3 GHz: EKF 0.31 / 1.08 ms, "
        "MPF 0.26 / 2.5 ms)\n");
    std::printf("  %-10s %12s %12s\n", "algorithm", "prediction", "update");
    for (const auto& [name, row] : at_ten) {
      std::printf("  %-10s %9.4f ms %9.4f ms\n", name.c_str(), row.predict_ms, row.update_ms);
    }
  }
  return 0;
}
