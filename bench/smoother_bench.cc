// What the smoother costs per scan against map size and trajectory length, side by side with
// the EKF in one run, and what its full optimization costs at the end of a run. The per-scan
// solve is bounded by the window, so its time must follow the landmarks in view, not the map or
// the trajectory; the full optimization grows with both and runs in the background.
//
//   smoother_bench [--landmarks 25,50,100] [--laps 2,5,10] [--victoria-park DIR --config FILE]
//
// With --victoria-park the whole dataset (ACFR detections) runs in process through the
// pipeline with the given config (algorithm forced to the smoother) and the last full
// optimization (SlamPipeline::Finish) is timed at its end.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "clients/datasets/victoria_park.h"
#include "core/eval/experiment.h"
#include "core/sim/scenario.h"
#include "proto/config_file.h"
#include "proto/conversion.h"

namespace {

using namespace rsp;
using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

struct Row {
  double update_ms = 0.0;  // Mean per scan (the update stage).
  double finish_ms = 0.0;  // The end of the run's last step (the smoother's full optimization).
  double ate_m = 0.0;
  int landmarks = 0;
};

// landmarks > 0: a generated world of that many, driven once; else Case Study One's ten posts.
Row RunSimulated(core::Algorithm algorithm, int landmarks, int laps) {
  core::Scenario scenario =
      landmarks > 0 ? core::GeneratedWorld(landmarks, 2.0, 7) : core::CaseStudyOne();
  scenario.laps = laps;
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = algorithm;
  options.maintenance.max_landmarks = 4 * std::max(landmarks, 25);
  std::unique_ptr<core::SlamPipeline> pipeline;
  if (!core::SlamPipeline::Create(options, {scenario.initial_pose, Eigen::Matrix3d::Zero()},
                                  &pipeline)
           .ok()) {
    std::fprintf(stderr, "invalid options\n");
    std::exit(1);
  }
  core::Simulator sim(scenario, {}, 3);
  core::SimulationStep step;
  std::vector<core::TrajectorySample> samples;
  core::DeadReckoning dead_reckoning(scenario.initial_pose);
  while (sim.Next(&step)) {
    if (step.scan) (void)pipeline->AddScan(*step.scan);
    (void)pipeline->AddOdometry(step.odometry);
    if (step.scan) {
      samples.push_back({step.time, pipeline->pose().pose, step.true_pose,
                         dead_reckoning.Track(step.odometry.pose)});
    }
  }
  Row row;
  const auto start = Clock::now();
  pipeline->Finish();
  row.finish_ms = Ms(start);
  row.update_ms = pipeline->stage_times().update.mean_s() * 1e3;
  row.ate_m = core::EvaluateTrajectory(samples).ate_rmse_m;
  row.landmarks = static_cast<int>(pipeline->confirmed_landmarks().size());
  return row;
}

int RunVictoriaPark(const std::string& folder, const std::string& config_file) {
  clients::Dataset dataset;
  if (const core::Status status = clients::ReadVictoriaPark(folder, {}, &dataset); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return 1;
  }
  core::PipelineOptions options;
  if (const core::Status status = proto::LoadPipelineOptions(config_file, &options); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return 1;
  }
  options.algorithm = core::Algorithm::kSmoother;
  std::unique_ptr<core::SlamPipeline> pipeline;
  if (!core::SlamPipeline::Create(options, {dataset.initial_pose, Eigen::Matrix3d::Zero()},
                                  &pipeline)
           .ok()) {
    return 1;
  }
  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  const auto start = Clock::now();
  for (const auto& message : dataset.messages) {
    if (message.has_control()) {
      (void)pipeline->AddControl(
          {message.time(), {message.control().u0(), message.control().u1()}});
    } else if (message.has_observations()) {
      core::ObservationSet set;
      if (proto::FromProto(message.observations(), message.time(), noise, &set).ok()) {
        (void)pipeline->AddObservations(set);
      }
    }
  }
  const double stream_ms = Ms(start);
  const auto finish = Clock::now();
  pipeline->Finish();
  const double finish_ms = Ms(finish);
  std::printf("Victoria Park, %zu messages, smoother, in process (no service)\n",
              dataset.messages.size());
  std::printf("  %-34s %10.0f\n", "landmarks",
              static_cast<double>(pipeline->confirmed_landmarks().size()));
  std::printf("  %-34s %10.1f\n", "streaming wall time, s", stream_ms / 1e3);
  std::printf("  %-34s %10.3f\n", "update stage mean per scan, ms",
              pipeline->stage_times().update.mean_s() * 1e3);
  std::printf("  %-34s %10.1f\n", "final full optimization, ms", finish_ms);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Smoother cost per scan against map size and trajectory length, beside the EKF"};
  std::vector<int> landmark_counts{25, 50, 100};
  std::vector<int> laps{2, 5, 10};
  std::string victoria_park, config = "configs/victoria_park.textproto";
  app.add_option("--landmarks", landmark_counts, "map sizes: generated worlds, driven once")
      ->delimiter(',');
  app.add_option("--laps", laps, "trajectory lengths: laps of Case Study One (ten posts)")
      ->delimiter(',');
  app.add_option("--victoria-park", victoria_park, "also time the dataset's end (its folder)");
  app.add_option("--config", config, "with --victoria-park: the session config");
  CLI11_PARSE(app, argc, argv);

  std::printf("%9s %5s | %12s %12s %7s | %14s | %9s %9s\n", "landmarks", "laps", "ekf ms/scan",
              "smooth ms/scan", "ratio", "full opt ms", "ekf ATE", "sm ATE");
  auto row = [](int n, int lap) {
    const Row ekf = RunSimulated(core::Algorithm::kEkf, n, lap);
    const Row smoother = RunSimulated(core::Algorithm::kSmoother, n, lap);
    std::printf("%9d %5d | %12.3f %12.3f %7.1f | %14.1f | %9.4f %9.4f\n",
                n > 0 ? n : smoother.landmarks, lap, ekf.update_ms, smoother.update_ms,
                smoother.update_ms / std::max(1e-9, ekf.update_ms), smoother.finish_ms, ekf.ate_m,
                smoother.ate_m);
    std::fflush(stdout);
  };
  for (const int n : landmark_counts) row(n, 1);  // Map size grows, one pass.
  for (const int lap : laps) row(0, lap);         // Trajectory grows, ten posts.
  if (!victoria_park.empty()) return RunVictoriaPark(victoria_park, config);
  return 0;
}
