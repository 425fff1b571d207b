// Online calibration, the consistency monitor and recovery through the whole pipeline, on a
// simulated robot whose real turn is 0.7 of its commanded turn (the issue's "other MRCLAM
// dataset"), with landmarks along only half of its loop: half of every lap it drives blind.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/pipeline/slam_pipeline.h"

namespace rsp::core {
namespace {

constexpr double kTurnScale = 0.7;  // Real turn / commanded turn.
constexpr double kOmega = 0.15;     // Commanded turn rate, rad/s.

struct Outcome {
  double ate_m = 0.0;  // RMS position error over the scans.
  double final_error_m = 0.0;
  double final_heading_error_rad = 0.0;
  HealthState worst = HealthState::kConsistent;
  ConsistencyReport final_report;
  PipelineCounts counts;
  std::optional<CalibrationEstimate> calibration;
};

PipelineOptions Options(bool calibrate, bool recover) {
  PipelineOptions options;
  options.algorithm = Algorithm::kEkf;
  options.laser.min_range_m = 0.1;
  options.laser.max_range_m = 6.0;
  options.motion.type = MotionModelType::kVelocity;
  // Odometry noise as a user would state it for a robot whose commands are followed well.
  options.motion.noise.distance_var_per_m = 0.001;
  options.motion.noise.dtheta_var_per_rad = 0.01;
  options.motion.noise.dtheta_var_per_m = 0.001;
  options.motion.noise.heading_var_per_s = 1e-5;
  options.association.mode = AssociationMode::kKnownId;
  options.association.gate_chi2 = 16;
  options.maintenance.drop_confirmed_after_misses = 0;  // Identities: a landmark stays mapped.
  options.observation_noise.range_sigma_m = 0.05;
  options.observation_noise.bearing_sigma_rad = 0.02;
  options.calibration.odometry = calibrate;
  if (!recover) options.consistency.recover_after_rejections = 0;
  return options;
}

// Three laps of a commanded circle at 0.3 m/s, 0.15 rad/s; 50 Hz controls, 10 Hz sightings.
Outcome Drive(const PipelineOptions& options, Algorithm algorithm = Algorithm::kEkf) {
  PipelineOptions chosen = options;
  chosen.algorithm = algorithm;
  chosen.particles.pose_particles = 300;
  std::unique_ptr<SlamPipeline> pipeline;
  const Status created =
      SlamPipeline::Create(chosen, {{}, Eigen::Matrix3d::Identity() * 1e-8}, &pipeline);
  EXPECT_TRUE(created.ok()) << created.message();
  Outcome run;
  if (!pipeline) return run;
  const double v = 0.3, omega = kOmega, true_omega = kTurnScale * omega;
  const double radius = v / true_omega;
  // Landmarks 1.5 m outside the true circle (centre (0, radius)), on the half y > radius.
  std::vector<Eigen::Vector2d> landmarks;
  for (int k = 0; k < 9; ++k) {
    const double a = kPi * k / 8.0;
    landmarks.emplace_back((radius + 1.5) * std::cos(a), radius + (radius + 1.5) * std::sin(a));
  }
  std::mt19937_64 rng(7);
  std::normal_distribution<double> range_noise(0.0, 0.05), bearing_noise(0.0, 0.02);
  const double lap = 2 * kPi / true_omega;
  Pose2 truth;
  const double dt = 0.02;
  double squared_error = 0.0;
  int scans = 0;
  for (int tick = 0; tick * dt < 3 * lap; ++tick) {
    const double t = tick * dt;
    EXPECT_TRUE(pipeline->AddControl({t, {v, omega}}).ok());
    if (tick % 5 == 0 && tick > 0) {
      ObservationSet set;
      set.time = t;
      for (size_t k = 0; k < landmarks.size(); ++k) {
        const Eigen::Vector2d d = truth.Inverse().TransformPoint(landmarks[k]);
        const double range = d.norm(), bearing = std::atan2(d.y(), d.x());
        if (range > 6.0 || std::abs(bearing) > 0.5) continue;  // A 1 rad camera.
        RangeBearing z;
        z.range = range + range_noise(rng);
        z.bearing = bearing + bearing_noise(rng);
        z.covariance = Eigen::Vector2d(0.05 * 0.05, 0.02 * 0.02).asDiagonal();
        z.known_id = static_cast<int64_t>(k);
        set.observations.push_back(z);
      }
      EXPECT_TRUE(pipeline->AddObservations(set).ok());
      run.worst = std::max(run.worst, pipeline->consistency().state);
      squared_error += (pipeline->pose().pose.translation() - truth.translation()).squaredNorm();
      ++scans;
    }
    // The true motion over the tick: an arc at the real turn rate.
    truth = ApplyArc(truth, {v * dt, true_omega * dt}).pose;
  }
  pipeline->Flush();
  const Pose2 estimate = pipeline->pose().pose;
  run.ate_m = std::sqrt(squared_error / scans);
  run.final_error_m = (estimate.translation() - truth.translation()).norm();
  run.final_heading_error_rad = std::abs(WrapAngle(estimate.theta - truth.theta));
  run.final_report = pipeline->consistency();
  run.counts = pipeline->counts();
  run.calibration = pipeline->calibration();
  return run;
}

TEST(CalibratingPipelineTest, TheEkfLearnsTheTurnScaleAndStaysConsistent) {
  const Outcome run = Drive(Options(/*calibrate=*/true, /*recover=*/true));
  ASSERT_TRUE(run.calibration.has_value());
  // At one commanded turn rate only k_theta omega + b is observable, not each: that is checked.
  const Calibration& c = run.calibration->mean;
  EXPECT_NEAR(c.turn_scale * kOmega + c.turn_bias, kTurnScale * kOmega, 0.003);
  EXPECT_NEAR(c.distance_scale, 1.0, 0.02);
  EXPECT_LT(run.ate_m, 0.2);
  EXPECT_LT(run.final_error_m, 0.3);
  EXPECT_LT(run.final_heading_error_rad, 0.1);
  EXPECT_EQ(run.final_report.state, HealthState::kConsistent) << run.final_report.reason;
  EXPECT_NE(run.worst, HealthState::kDiverged);
}

TEST(CalibratingPipelineTest, WithoutCalibrationOrRecoveryTheMonitorSaysDiverged) {
  const Outcome run = Drive(Options(/*calibrate=*/false, /*recover=*/false));
  EXPECT_FALSE(run.calibration.has_value());
  EXPECT_EQ(run.final_report.state, HealthState::kDiverged) << run.final_report.reason;
  EXPECT_NE(run.final_report.reason.find("rejected"), std::string::npos);
  EXPECT_GT(run.ate_m, 1.0);
  EXPECT_EQ(run.final_report.recoveries, 0);
  EXPECT_GT(run.final_report.rejected_sightings, run.counts.matched / 2);
}

TEST(CalibratingPipelineTest, RecoveryRematchesRejectedSightingsWithoutCalibration) {
  const Outcome lost = Drive(Options(/*calibrate=*/false, /*recover=*/false));
  const Outcome recovered = Drive(Options(/*calibrate=*/false, /*recover=*/true));
  EXPECT_GT(recovered.final_report.recoveries, 0);
  EXPECT_GT(recovered.counts.matched, 2 * lost.counts.matched);
  // Each lap still drifts while blind: the recovery re-acquires, it cannot calibrate.
  EXPECT_LT(recovered.ate_m, lost.ate_m / 2);
  EXPECT_LT(recovered.ate_m, 1.0);
}

TEST(CalibratingPipelineTest, ParticleFiltersLearnTheTurnScaleToo) {
  for (const Algorithm algorithm : {Algorithm::kMpf, Algorithm::kFastSlam2}) {
    SCOPED_TRACE(AlgorithmName(algorithm));
    const Outcome run = Drive(Options(/*calibrate=*/true, /*recover=*/true), algorithm);
    const Outcome uncalibrated = Drive(Options(/*calibrate=*/false, /*recover=*/true), algorithm);
    ASSERT_TRUE(run.calibration.has_value());
    const Calibration& c = run.calibration->mean;
    EXPECT_NEAR(c.turn_scale * kOmega + c.turn_bias, kTurnScale * kOmega, 0.01);
    EXPECT_LT(run.ate_m, 0.6);
    EXPECT_LT(run.ate_m, 0.7 * uncalibrated.ate_m);  // MPF: 0.48 against 0.83 m.
  }
}

}  // namespace
}  // namespace rsp::core
