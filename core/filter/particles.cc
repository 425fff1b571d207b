#include "core/filter/particles.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/common/validate.h"

namespace rsp::core {

Status ParticleOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckCount(pose_particles, 1, kMaxPoseParticles, "particles.pose_particles"));
  RSP_RETURN_IF_ERROR(
      CheckCount(landmark_particles, 1, kMaxLandmarkParticles, "particles.landmark_particles"));
  if (!(resample_ess_fraction >= 0.0 && resample_ess_fraction <= 1.0)) {
    return Status::InvalidArgument("resample_ess_fraction must be in [0, 1], got " +
                                   std::to_string(resample_ess_fraction));
  }
  RSP_RETURN_IF_ERROR(CheckNonNegative(independent_sighting_m, "particles.independent_sighting_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(max_scan_ms, "particles.max_scan_ms"));
  RSP_RETURN_IF_ERROR(
      CheckCount(min_pose_particles, 1, kMaxPoseParticles, "particles.min_pose_particles"));
  if (max_scan_ms > 0.0 && min_pose_particles > pose_particles) {
    return Status::InvalidArgument("particles.min_pose_particles (" +
                                   std::to_string(min_pose_particles) +
                                   ") must not exceed pose_particles (" +
                                   std::to_string(pose_particles) + ") with max_scan_ms set");
  }
  return noise.Validate();
}

double LogSumExp(const std::vector<double>& log_values) {
  const double kNegInf = -std::numeric_limits<double>::infinity();
  double top = kNegInf;
  for (const double v : log_values) top = std::max(top, v);
  if (top == kNegInf) return kNegInf;
  double sum = 0.0;
  for (const double v : log_values) sum += std::exp(v - top);
  return top + std::log(sum);
}

void NormalizeLogWeights(std::vector<double>* log_weights) {
  const double total = LogSumExp(*log_weights);
  if (!std::isfinite(total)) {
    std::fill(log_weights->begin(), log_weights->end(),
              -std::log(static_cast<double>(log_weights->size())));
    return;
  }
  for (double& w : *log_weights) w -= total;
}

double EffectiveSampleSize(const std::vector<double>& log_weights) {
  double sum2 = 0.0;
  for (const double w : log_weights) sum2 += std::exp(2.0 * w);
  return sum2 > 0.0 ? 1.0 / sum2 : 0.0;
}

std::vector<int> SystematicResample(const std::vector<double>& log_weights, Random& random,
                                    int slots) {
  const int n = static_cast<int>(log_weights.size());
  if (slots <= 0) slots = n;
  std::vector<int> parents(slots);
  const double step = 1.0 / slots;
  double pointer = step * static_cast<double>(random() >> 11) / 9007199254740992.0;
  double cumulative = std::exp(log_weights[0]);
  int i = 0;
  for (int slot = 0; slot < slots; ++slot) {
    while (pointer > cumulative && i < n - 1) cumulative += std::exp(log_weights[++i]);
    parents[slot] = i;
    pointer += step;
  }
  return parents;
}

PoseMoments WeightedPoseMoments(const std::vector<Pose2>& poses,
                                const std::vector<double>& log_weights) {
  PoseMoments moments;
  double x = 0.0, y = 0.0, c = 0.0, s = 0.0;
  for (size_t i = 0; i < poses.size(); ++i) {
    const double w = std::exp(log_weights[i]);
    x += w * poses[i].x;
    y += w * poses[i].y;
    c += w * std::cos(poses[i].theta);
    s += w * std::sin(poses[i].theta);
  }
  moments.mean = {x, y, std::atan2(s, c)};
  for (size_t i = 0; i < poses.size(); ++i) {
    const double w = std::exp(log_weights[i]);
    const Eigen::Vector3d d(poses[i].x - x, poses[i].y - y,
                            WrapAngle(poses[i].theta - moments.mean.theta));
    moments.covariance += w * d * d.transpose();
  }
  return moments;
}

PointMoments WeightedPointMoments(const std::vector<Eigen::Vector2d>& points,
                                  const std::vector<double>& log_weights) {
  PointMoments moments;
  for (size_t i = 0; i < points.size(); ++i) moments.mean += std::exp(log_weights[i]) * points[i];
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d d = points[i] - moments.mean;
    moments.covariance += std::exp(log_weights[i]) * d * d.transpose();
  }
  return moments;
}

void ParticleBudget::Record(int particles, double update_ms) {
  if (options_.max_scan_ms <= 0.0 || particles <= 0 || !(update_ms >= 0.0)) return;
  const double cost = update_ms / particles;
  // A quarter of each new update: one slow scan (a page fault, a busy core) moves it little.
  cost_per_particle_ms_ =
      cost_per_particle_ms_ > 0.0 ? 0.75 * cost_per_particle_ms_ + 0.25 * cost : cost;
}

void ParticleBudget::RecordSince(int particles, std::chrono::steady_clock::time_point start) {
  Record(
      particles,
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
}

int ParticleBudget::Count(int particles) const {
  if (options_.max_scan_ms <= 0.0) return options_.pose_particles;
  double target = options_.pose_particles;
  if (cost_per_particle_ms_ > 0.0) target = 0.8 * options_.max_scan_ms / cost_per_particle_ms_;
  target = std::min(target, 2.0 * std::max(particles, 1));
  return static_cast<int>(std::clamp(target, static_cast<double>(options_.min_pose_particles),
                                     static_cast<double>(options_.pose_particles)));
}

double KernelBandwidth(int n, int d) {
  return std::pow(4.0 / (static_cast<double>(n) * (d + 2.0)), 1.0 / (d + 4.0));
}

Calibration SampleCalibrationPrior(const CalibrationOptions& options, Random& random) {
  Calibration calibration;
  calibration.set_odometry(calibration.odometry() +
                           SampleGaussian(OdometryCalibrationPrior(options), random));
  return calibration;
}

void WalkCalibration(const CalibrationOptions& options, double dt, Random& random,
                     Calibration* calibration) {
  calibration->set_odometry(calibration->odometry() +
                            SampleGaussian(OdometryCalibrationWalk(options, dt), random));
}

void PutCalibration(const Calibration& calibration, StateWriter* out) {
  out->PutMatrix(calibration.odometry());
}

bool GetCalibration(StateReader* in, Calibration* calibration) {
  Eigen::Vector3d odometry;
  if (!in->GetMatrix(&odometry)) return false;
  calibration->set_odometry(odometry);
  return true;
}

CalibrationEstimate WeightedCalibration(const std::vector<Calibration>& calibrations,
                                        const std::vector<double>& log_weights) {
  CalibrationEstimate estimate;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), square = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < calibrations.size(); ++i) {
    const double w = std::exp(log_weights[i]);
    mean += w * calibrations[i].odometry();
    square += w * calibrations[i].odometry().cwiseAbs2();
  }
  estimate.mean.set_odometry(mean);
  estimate.sigma.head<3>() = (square - mean.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  return estimate;
}

void RejuvenateCalibrations(std::vector<Calibration>* calibrations, Random& random) {
  const int n = static_cast<int>(calibrations->size());
  if (n < 2) return;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Calibration& c : *calibrations) mean += c.odometry() / n;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const Calibration& c : *calibrations) {
    const Eigen::Vector3d d = c.odometry() - mean;
    covariance += d * d.transpose() / n;
  }
  const double h = KernelBandwidth(n, 3);
  const double shrink = std::sqrt(1.0 - h * h);
  const Eigen::Matrix3d jitter = h * h * covariance;
  for (Calibration& c : *calibrations) {
    c.set_odometry(shrink * c.odometry() + (1.0 - shrink) * mean + SampleGaussian(jitter, random));
  }
}

}  // namespace rsp::core
