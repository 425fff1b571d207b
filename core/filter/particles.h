#ifndef RSP_CORE_FILTER_PARTICLES_H_
#define RSP_CORE_FILTER_PARTICLES_H_

#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "core/common/pose2.h"
#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/filter/noise_distribution.h"
#include "core/filter/random.h"
#include "core/motion/calibration.h"

// Building blocks shared by the particle-filter SLAM algorithms (MPF, FastSLAM 2.0). Weights are
// kept as natural logarithms so that products of thousands of likelihoods never underflow.
namespace rsp::core {

struct ParticleOptions {
  // Upper bounds (Validate): 10^5 pose particles already take seconds per scan.
  static constexpr int kMaxPoseParticles = 100000;
  static constexpr int kMaxLandmarkParticles = 10000;
  int pose_particles = 100;            // N_L, the paper's localisation filter (MPF, FastSLAM).
  int landmark_particles = 10;         // N_m, per landmark filter (MPF only).
  double resample_ess_fraction = 0.5;  // Resample when ESS < this fraction of the particle count.
  uint64_t seed = 1;                   // Every random draw of a filter comes from this seed.
  NoiseDistributionOptions noise;      // MPF's process and measurement noise law.
  // MPF: the robot's motion (travel plus turn times the range) after which a landmark's next
  // sighting counts as independent of its last. Sightings from nearby poses share the pose's
  // error, which the factored posterior does not hold, so each is tempered by the share of
  // this motion made since the last (0: every sighting counts fully, as in the paper).
  double independent_sighting_m = 0.0;
  // A time budget per scan update (0: none): the pose particle count adapts, between
  // min_pose_particles and pose_particles, so that an update takes about max_scan_ms here.
  double max_scan_ms = 0.0;
  int min_pose_particles = 10;
  // Per-particle odometry calibration (when CalibrationOptions::odometry is on).
  bool calibrate_odometry = true;

  Status Validate() const;
};

// log(sum(exp(v))) without overflow or underflow; -inf for an empty or all -inf input.
double LogSumExp(const std::vector<double>& log_values);

// Shifts log weights so that their exponentials sum to one. All -inf (every particle
// impossible) resets them to uniform: the caller's estimate then stays where it was.
void NormalizeLogWeights(std::vector<double>* log_weights);

// Effective sample size 1 / sum(w^2) of normalised log weights (Kong et al. 1994).
double EffectiveSampleSize(const std::vector<double>& log_weights);

// Systematic (low-variance) resampling (Thrun et al. 2005, table 4.4): one uniform draw, N
// evenly spaced pointers into the cumulative weights. Returns the chosen parent of each slot;
// `slots` of them (0: as many as there are weights).
std::vector<int> SystematicResample(const std::vector<double>& log_weights, Random& random,
                                    int slots = 0);

// The pose particle count for particles.max_scan_ms. It follows the cost of one particle in an
// update (smoothed over the last updates) and aims at 80 % of the budget, so that a scan with
// more landmarks in view than usual still fits; it grows at most twofold per update. Timing is
// the machine's: with a budget, a replay of the same input may settle on other counts.
class ParticleBudget {
 public:
  explicit ParticleBudget(const ParticleOptions& options) : options_(options) {}
  // Records an update of `particles` particles that took `update_ms`, or that began at `start`.
  void Record(int particles, double update_ms);
  void RecordSince(int particles, std::chrono::steady_clock::time_point start);
  // The count the next resampling should draw (pose_particles without a budget).
  int Count(int particles) const;
  // Whether Count differs from `particles` by more than a tenth: worth a resampling of its own.
  bool Resizes(int particles) const {
    return std::abs(Count(particles) - particles) > particles / 10;
  }
  double cost_per_particle_ms() const { return cost_per_particle_ms_; }
  void set_cost_per_particle_ms(double cost) { cost_per_particle_ms_ = cost; }

 private:
  ParticleOptions options_;
  double cost_per_particle_ms_ = 0.0;  // 0: nothing measured yet.
};

// Weighted mean and covariance of poses under normalised log weights; the heading mean is the
// circular mean and heading deviations are wrapped.
struct PoseMoments {
  Pose2 mean;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};
PoseMoments WeightedPoseMoments(const std::vector<Pose2>& poses,
                                const std::vector<double>& log_weights);

struct PointMoments {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
};
PointMoments WeightedPointMoments(const std::vector<Eigen::Vector2d>& points,
                                  const std::vector<double>& log_weights);

// Per-particle odometry calibration (core/motion/calibration.h): each pose particle carries its
// own c = (k_d, k_theta, b), drawn from the prior and walking over time; resampling keeps the
// values that explain the observations. Shared by MPF and FastSLAM 2.0 (the range bias is the
// EKF's only).
Calibration SampleCalibrationPrior(const CalibrationOptions& options, Random& random);
void WalkCalibration(const CalibrationOptions& options, double dt, Random& random,
                     Calibration* calibration);
// After a resampling (equal weights): shrinks each calibration towards the mean and jitters it
// by the kernel bandwidth (Liu & West 2001), so that the copies of a few parents spread again
// without the cloud's variance growing: a static parameter would otherwise collapse onto the
// few values that explained the first scans.
void RejuvenateCalibrations(std::vector<Calibration>* calibrations, Random& random);
// A particle's calibration in a snapshot: (k_d, k_theta, b) as one vector.
void PutCalibration(const Calibration& calibration, StateWriter* out);
bool GetCalibration(StateReader* in, Calibration* calibration);
// Weighted mean and standard deviations of the particles' calibrations.
CalibrationEstimate WeightedCalibration(const std::vector<Calibration>& calibrations,
                                        const std::vector<double>& log_weights);

// Bandwidth factor h of a Gaussian kernel for n samples in d dimensions (Silverman's rule,
// the regularised particle filter of Musso et al. 2001).
double KernelBandwidth(int n, int d);

// Log density of N(residual; 0, S) given S's inverse and log determinant.
inline double LogGaussian2(const Eigen::Vector2d& residual, const Eigen::Matrix2d& S_inverse,
                           double log_det_S) {
  return -0.5 * (residual.dot(S_inverse * residual) + log_det_S) - kLog2Pi;
}

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_PARTICLES_H_
