// Where MPF's error on real data comes from (issue 35's first step: find out before changing
// anything). MRCLAM robots with their identities, in process through the pipeline with the
// shipped config, the EKF beside the MPF, and the MPF again with one suspect taken out at a
// time (diagnostics only, nothing here goes into a config):
//   - depletion: the pose filter's effective sample size after each update (mean, as a share
//     of N_L) and the share of updates that resampled;
//   - proposal against likelihood: the share of sightings whose innovation falls in the 1 %
//     tail of the predicted distribution (NIS > 9.21, 2 dof), judged before each update;
//   - the landmark filters' spread against the EKF's landmark sigma, and both against the
//     landmarks' real error after the rigid fit of the map onto Vicon: NEES per landmark
//     (expectation 2);
//   - calibration: the MPF calibrating odometry per particle, and the MPF on ranges corrected by
//     the EKF's final range bias (the particle filters estimate none).
//
//   mpf_diagnosis --data ../shared/datasets/utias_mrclam/MRCLAM_Dataset1 [--robots 1,2,3,4,5]
//                 [--config configs/mrclam.textproto] [--pose-particles N] [--seeds N]
//                 [--independent-sighting-m M]
#include <CLI/CLI.hpp>
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "clients/datasets/dataset_scoring.h"
#include "clients/datasets/mrclam.h"
#include "core/pipeline/slam_pipeline.h"
#include "proto/config_file.h"
#include "proto/conversion.h"

namespace {

using namespace rsp;

constexpr double kTailChi2 = 9.21;  // The 99 % point of chi-square, 2 dof.

struct Diagnosis {
  double ate_m = 0.0;
  double ess_share = 0.0;         // Mean ESS / N_L after the updates (particle filters).
  double resampled_share = 0.0;   // Of the updates, those that left uniform weights.
  double tail_share = 0.0;        // Of the sightings of mapped landmarks, NIS > kTailChi2.
  double landmark_sigma_m = 0.0;  // Mean sqrt(trace) of the final landmark covariances.
  double landmark_error_m = 0.0;  // Mean distance to Vicon.
  double landmark_nees = 0.0;     // Mean e^T P^-1 e (expectation 2).
  double range_bias_m = 0.0;      // The filter's estimate, where it has one.
};

std::optional<Diagnosis> Run(const std::string& folder, int robot, double range_offset_m,
                             core::PipelineOptions options) {
  clients::MrclamOptions reading;
  reading.robot = robot;
  reading.range_offset_m = range_offset_m;
  clients::Dataset dataset;
  if (const core::Status status = clients::ReadMrclam(folder, reading, &dataset); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return std::nullopt;
  }
  std::unique_ptr<core::SlamPipeline> pipeline;
  if (const core::Status status = core::SlamPipeline::Create(
          options, {dataset.initial_pose, Eigen::Matrix3d::Zero()}, &pipeline);
      !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return std::nullopt;
  }
  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  const double n_pose = options.particles.pose_particles;
  clients::Trajectory estimate;
  Diagnosis d;
  int64_t updates = 0, resampled = 0, sightings = 0, tail = 0;
  for (const auto& message : dataset.messages) {
    if (message.has_control()) {
      (void)pipeline->AddControl(
          {message.time(), {message.control().u0(), message.control().u1()}});
    } else if (message.has_observations()) {
      core::ObservationSet set;
      if (!proto::FromProto(message.observations(), message.time(), noise, &set).ok()) continue;
      const core::SlamFilter& filter = pipeline->filter();
      for (const core::RangeBearing& z : set.observations) {
        const std::optional<int64_t> id = filter.FindByKnownId(z.known_id);
        if (!id) continue;
        const core::LandmarkPrediction p = filter.PredictObservation(*id);
        const Eigen::Vector2d r(z.range - p.z_hat.x(), core::WrapAngle(z.bearing - p.z_hat.y()));
        const Eigen::Matrix2d S = p.covariance + z.covariance;
        ++sightings;
        tail += r.dot(S.ldlt().solve(r)) > kTailChi2;
      }
      (void)pipeline->AddObservations(set);
      if (const std::optional<double> ess = pipeline->filter().effective_sample_size()) {
        ++updates;
        d.ess_share += *ess / n_pose;
        resampled += *ess > n_pose * (1.0 - 1e-9);  // Uniform weights: just resampled.
      }
    }
    estimate.emplace_back(message.time(), pipeline->pose().pose);
  }
  pipeline->Finish();
  d.ate_m =
      clients::ScoreAgainstTruth(estimate, dataset.truth, clients::kMaxEstimateGapS).ate_rmse_m;
  if (updates > 0) {
    d.ess_share /= updates;
    d.resampled_share = static_cast<double>(resampled) / updates;
  }
  d.tail_share = sightings > 0 ? static_cast<double>(tail) / sightings : 0.0;
  // Errors after the rigid fit of the map onto Vicon (the map's frame is the first pose's,
  // held to Vicon only by it), with the identities Dataset 1 exchanges put back.
  std::map<int64_t, Eigen::Vector2d> truth = dataset.landmark_truth;
  for (const auto& [a, b] :
       clients::FindSwappedIdentities(clients::SightedLandmarkPositions(dataset), truth)) {
    std::swap(truth[a], truth[b]);
  }
  std::vector<core::LandmarkEstimate> map;
  std::vector<Eigen::Vector2d> from, to;
  for (const core::LandmarkEstimate& l : pipeline->filter().landmarks()) {
    const auto it = truth.find(l.known_id);
    if (it == truth.end()) continue;
    map.push_back(l);
    from.push_back(l.position);
    to.push_back(it->second);
  }
  if (map.size() >= 2) {
    const core::Pose2 fit = core::FitRigid2d(from, to);
    for (size_t k = 0; k < map.size(); ++k) {
      const Eigen::Vector2d e = fit.TransformPoint(from[k]) - to[k];
      const Eigen::Matrix2d R = Eigen::Rotation2Dd(fit.theta).toRotationMatrix();
      const Eigen::Matrix2d P = R * map[k].covariance * R.transpose();
      d.landmark_sigma_m += std::sqrt(P.trace()) / map.size();
      d.landmark_error_m += e.norm() / map.size();
      d.landmark_nees += e.dot(P.ldlt().solve(e)) / map.size();
    }
  }
  if (const auto calibration = pipeline->filter().calibration()) {
    d.range_bias_m = calibration->mean.range_bias;
  }
  return d;
}

void Print(int robot, const char* what, const Diagnosis& d, bool particles) {
  std::printf("%5d %-28s %7.3f", robot, what, d.ate_m);
  if (particles) {
    std::printf(" %7.2f %8.2f", d.ess_share, d.resampled_share);
  } else {
    std::printf(" %7s %8s", "-", "-");
  }
  std::printf(" %7.3f %8.3f %8.3f %8.1f\n", d.tail_share, d.landmark_sigma_m, d.landmark_error_m,
              d.landmark_nees);
  std::fflush(stdout);
}

// One run varies with the seed by more than most changes move it: the ATE over seeds 1..N.
int SeedSpread(const std::string& folder, const std::vector<int>& robots, int seeds,
               const core::PipelineOptions& shipped) {
  std::printf("%5s %-28s %7s %7s %7s  (%d seeds)\n", "robot", "run", "mean m", "min m", "max m",
              seeds);
  for (const int robot : robots) {
    for (const bool calibrated : {true, false}) {
      core::PipelineOptions mpf = shipped;
      mpf.algorithm = core::Algorithm::kMpf;
      mpf.particles.calibrate_odometry = calibrated;
      double sum = 0.0, low = 1e300, high = 0.0;
      for (int seed = 1; seed <= seeds; ++seed) {
        mpf.particles.seed = seed;
        const std::optional<Diagnosis> d = Run(folder, robot, 0.0, mpf);
        if (!d) return 1;
        sum += d->ate_m;
        low = std::min(low, d->ate_m);
        high = std::max(high, d->ate_m);
      }
      std::printf("%5d %-28s %7.3f %7.3f %7.3f\n", robot,
                  calibrated ? "MPF, calibrating per particle" : "MPF, no odometry calibration",
                  sum / seeds, low, high);
      std::fflush(stdout);
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Where MPF's error on MRCLAM comes from: depletion, proposal, landmark spread, "
      "calibration (diagnostics, beside the EKF)"};
  std::string folder, config_file = "configs/mrclam.textproto";
  std::vector<int> robots{1, 2, 3, 4, 5};
  int pose_particles = 0, seeds = 1;
  double independent_sighting_m = -1.0;
  app.add_option("--data", folder, "an MRCLAM dataset folder")->required();
  app.add_option("--config", config_file, "the session config (known association)");
  app.add_option("--robots", robots, "robots to run, 1 to 5")->delimiter(',');
  app.add_option("--pose-particles", pose_particles, "override N_L (0: the config's)");
  app.add_option("--independent-sighting-m", independent_sighting_m,
                 "override particles.independent_sighting_m (negative: the config's)");
  app.add_option("--seeds", seeds,
                 "above 1: the MPF runs with seeds 1..N, their ATE as mean [min, max] only")
      ->check(CLI::Range(1, 100));
  CLI11_PARSE(app, argc, argv);

  core::PipelineOptions shipped;
  if (const core::Status status = proto::LoadPipelineOptions(config_file, &shipped); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return 1;
  }
  if (pose_particles > 0) shipped.particles.pose_particles = pose_particles;
  if (independent_sighting_m >= 0.0) {
    shipped.particles.independent_sighting_m = independent_sighting_m;
  }
  if (seeds > 1) return SeedSpread(folder, robots, seeds, shipped);
  std::printf("%5s %-28s %7s %7s %8s %7s %8s %8s %8s\n", "robot", "run", "ATE m", "ESS/N",
              "resampl", "tail", "lm sig m", "lm err m", "lm NEES");
  for (const int robot : robots) {
    core::PipelineOptions ekf = shipped, mpf = shipped;
    ekf.algorithm = core::Algorithm::kEkf;
    mpf.algorithm = core::Algorithm::kMpf;
    const std::optional<Diagnosis> e = Run(folder, robot, 0.0, ekf);
    const std::optional<Diagnosis> m = Run(folder, robot, 0.0, mpf);
    core::PipelineOptions calibrated = mpf;  // The config's odometry calibration per particle.
    calibrated.particles.calibrate_odometry = true;
    const std::optional<Diagnosis> u = Run(folder, robot, 0.0, calibrated);
    if (!e || !m || !u) return 1;
    const std::optional<Diagnosis> b = Run(folder, robot, e->range_bias_m, mpf);
    if (!b) return 1;
    Print(robot, "EKF", *e, false);
    Print(robot, "MPF", *m, true);
    Print(robot, "MPF, calibrating per particle", *u, true);
    char what[64];
    std::snprintf(what, sizeof what, "MPF, ranges - EKF b_r %.3f", e->range_bias_m);
    Print(robot, what, *b, true);
  }
  return 0;
}
