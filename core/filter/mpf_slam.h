#ifndef RSP_CORE_FILTER_MPF_SLAM_H_
#define RSP_CORE_FILTER_MPF_SLAM_H_

#include <Eigen/Core>
#include <memory>
#include <unordered_map>
#include <vector>

#include "core/filter/landmark_catalog.h"
#include "core/filter/noise_distribution.h"
#include "core/filter/particle_filter.h"
#include "core/filter/particles.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// Multiple Particle Filter SLAM (Yuen & MacDonald 2004; Yang et al., the paper, section 2): one
// particle filter of N_L robot poses and, per landmark, a separate filter of N_m world positions,
// so no landmark distribution has to be Gaussian. The joint posterior is factored as
// p(x) prod_j p(l_j); each filter is weighted by the observation marginalised over the others'
// particles. Prediction touches only the pose filter (O(N_L), independent of the map); an
// update touches the landmarks in view (O(N_L N_m k)). Pose and landmarks are reported as
// weighted means with covariances, never the heaviest particle (the paper's "sharp fluctuations").
// Process noise and measurement likelihood follow ParticleOptions::noise (Gaussian, as in the
// paper, or Student-t); a new landmark's particles are drawn from a Gaussian around its
// observation. With odometry calibration each pose particle carries its own (particles.h).
// Invariants: weights are normalised logs; every landmark filter has N_m particles.
class MpfSlam : public ParticleFilter {
 public:
  MpfSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
          const MotionNoiseOptions& noise, const ObservationModel& sensor,
          const ParticleOptions& particles, double grid_cell_m,
          const CalibrationSetup& calibration = {});

  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override;
  Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) override;

  size_t memory_bytes() const override;
  std::optional<double> effective_sample_size() const override;
  std::optional<int> pose_particle_count() const override {
    return static_cast<int>(poses_.size());
  }
  std::optional<CalibrationEstimate> calibration() const override;
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override;
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

  const std::vector<Pose2>& pose_particles() const { return poses_; }
  const std::vector<double>& pose_log_weights() const { return pose_log_weights_; }
  // A landmark's particles (world positions), for tests and watchers that ask for them.
  const std::vector<Eigen::Vector2d>& landmark_particles(int64_t landmark_id) const {
    return landmark_filters_.at(landmark_id).positions;
  }

 private:
  struct LandmarkFilter {
    std::vector<Eigen::Vector2d> positions;
    std::vector<double> log_weights;
    double travel_at_sighting = 0.0;  // The robot's odometer (travel_, turn_) at the last one.
    double turn_at_sighting = 0.0;
  };

  // The exponent of a sighting's likelihood in the landmark's weights (independent_sighting_m).
  double SightingShare(const LandmarkFilter& landmark, double range) const;
  LandmarkFilter NewLandmarkFilter() const;

  void ResampleLandmark(LandmarkFilter* filter);
  void ResamplePoses(int count);           // To `count` particles with equal weights.
  bool LoadCalibrations(StateReader* in);  // One per pose particle when calibrating.

  std::shared_ptr<const NoiseDistribution> noise_law_;  // Process noise and measurement weights.
  std::vector<Pose2> poses_;
  std::vector<double> pose_log_weights_;
  std::vector<Calibration> calibrations_;  // Per pose particle; empty without calibration.
  std::unordered_map<int64_t, LandmarkFilter> landmark_filters_;
  ParticleBudget budget_;
  double travel_ = 0.0;  // Total |distance| and |turn| of the increments so far.
  double turn_ = 0.0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_MPF_SLAM_H_
