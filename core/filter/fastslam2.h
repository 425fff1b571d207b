#ifndef RSP_CORE_FILTER_FASTSLAM2_H_
#define RSP_CORE_FILTER_FASTSLAM2_H_

#include <Eigen/Core>
#include <memory>
#include <unordered_set>
#include <vector>

#include "core/filter/landmark_catalog.h"
#include "core/filter/particle_filter.h"
#include "core/filter/particles.h"
#include "core/filter/persistent_map.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// FastSLAM 2.0 (Montemerlo et al. 2003): robot-path particles, each with its own map of 2x2
// landmark EKFs. Between scans every particle carries its predicted pose and the Gaussian of the
// motion since its last sample; at a scan the pose is drawn from the proposal that includes the
// scan's observations (the FastSLAM 2.0 proposal), weighted by the observations' predictive
// likelihood, and the particle's landmark EKFs are updated from the drawn pose. Each particle
// associates the scan's observations with its own map (greedy maximum likelihood within the
// gate, among the landmarks the shared association found in view). Maps are PersistentMaps, so
// resampling copies a map in O(1) and a scan costs O(M k log N).
// Reported landmarks are the particle mixture's moments, refreshed for the landmarks a scan
// touched (the others change only through resampling, which leaves their mixture nearly as is).
class FastSlam2 : public ParticleFilter {
 public:
  FastSlam2(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
            const MotionNoiseOptions& noise, const ObservationModel& sensor,
            const ParticleOptions& particles, double gate_chi2, double grid_cell_m,
            const CalibrationSetup& calibration = {});

  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  // A saved map's landmarks, the same in every particle's map, before the first step.
  Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override;

  size_t memory_bytes() const override;
  std::optional<double> effective_sample_size() const override;
  std::optional<int> pose_particle_count() const override {
    return static_cast<int>(particles_.size());
  }
  std::optional<CalibrationEstimate> calibration() const override;
  bool InflatePoseCovariance(const Eigen::Matrix3d& added) override;

  // Tree nodes reachable from all particles' maps together (shared nodes counted once).
  size_t distinct_map_nodes() const;
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

 private:
  struct LandmarkGaussian {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  };
  struct Particle {
    Pose2 pose;
    Eigen::Matrix3d motion_covariance = Eigen::Matrix3d::Zero();  // Since the last draw.
    PersistentMap<LandmarkGaussian> map;
    Calibration calibration;  // Its own odometry calibration (particles.h), if estimated.
  };
  struct Pairing {
    int observation;
    int64_t landmark_id;
  };

  std::vector<Pairing> AssociateInParticle(const Particle& particle,
                                           const std::vector<RangeBearing>& observations,
                                           const std::vector<Match>& matches) const;
  double ProposeAndWeigh(Particle* particle, const std::vector<RangeBearing>& observations,
                         const std::vector<Pairing>& pairings);
  void RefreshMoments(int64_t landmark_id);
  void RefreshPose();

  double gate_chi2_;
  std::vector<Particle> particles_;
  std::vector<double> log_weights_;
  ParticleBudget budget_;  // particles.max_scan_ms.
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_FASTSLAM2_H_
