#ifndef RSP_CORE_FILTER_SLAM_FILTER_H_
#define RSP_CORE_FILTER_SLAM_FILTER_H_

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/association/data_association.h"
#include "core/common/pose2.h"
#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/motion/calibration.h"
#include "core/motion/motion_model.h"
#include "core/sensor/measurements.h"

namespace rsp::core {

struct PoseEstimate {
  Pose2 pose;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};

enum class LandmarkStatus { kTentative, kConfirmed };

struct LandmarkEstimate {
  int64_t id = 0;
  int64_t known_id = kNoKnownId;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  LandmarkStatus status = LandmarkStatus::kConfirmed;
  int sightings = 0;
};

// A pose of the estimated trajectory, keyed by robot and robot time: what a smoother (or a
// multi-robot filter) revises. Robot 0 is a session's only robot today.
struct PoseKey {
  int robot_id = 0;
  double time = 0.0;
};

// Past poses the estimate has changed: every pose of `robot_id` from `from_time` on is now as
// listed (a smoother's re-optimisation, a loop closure). Filters never revise the past.
struct TrajectoryRevision {
  int robot_id = 0;
  double from_time = 0.0;
  std::vector<std::pair<PoseKey, Pose2>> poses;  // In time order.
};

// Which landmarks changed since the filter was last asked: what a session publishes, so a
// step's cost follows what changed, not the map's size.
struct LandmarkChanges {
  bool all = false;              // Every landmark may have moved (an EKF update).
  std::vector<int64_t> changed;  // Added, moved or re-sighted (without `all`).
  std::vector<int64_t> removed;
  // Changed, with the estimate to publish: the compressed EKF gives the rest of its map as of
  // its last global update once the background pass has it (reading each again would cost the
  // pass). Not saved: a restored session publishes its whole map.
  std::vector<LandmarkEstimate> given;
  bool empty() const { return !all && changed.empty() && removed.empty() && given.empty(); }
};

// The Bayesian prediction and update stages of one SLAM algorithm over the robot pose and the
// confirmed landmarks. Everything else (extraction, association, map maintenance, timing,
// multi-rate input) is the pipeline's and shared by all algorithms.
class SlamFilter : public LandmarkMapView {
 public:
  // The robot time the estimate stands at, before each correction (a smoother keys its poses
  // by it); filters need no clock.
  virtual void SetTime(double /*time*/) {}

  // Moves the estimate by one motion increment taken over dt seconds.
  virtual void Predict(const Increment& increment, double dt) = 0;

  // Corrects the estimate with the matched observations of one scan, as one batched update.
  // A match naming no mapped landmark or no observation is INVALID_ARGUMENT, and nothing
  // changes. A numerically unusable update (EKF: S not positive definite) is skipped and counted.
  virtual Status Update(const std::vector<RangeBearing>& observations,
                        const std::vector<Match>& matches) = 0;

  // Adds a landmark initialised from one observation; returns its id (ids are never reused).
  virtual int64_t AddLandmark(const RangeBearing& observation) = 0;

  // Removes a landmark and everything the estimate knew of it.
  virtual void RemoveLandmark(int64_t landmark_id) = 0;

  // Two landmarks found to be one object mapped twice: `drop` is merged into `keep` (its
  // sightings count for `keep`) and removed. The EKF applies it exactly, as the measurement that
  // the two are one point; the smoother re-points `drop`'s factors to `keep` once a test on a
  // copy passes (FAILED_PRECONDITION with the reason when it does not, nothing changed); the
  // particle filters do not merge (FAILED_PRECONDITION).
  virtual Status MergeLandmarks(int64_t /*keep*/, int64_t /*drop*/) {
    return Status::FailedPrecondition(
        "this filter does not merge landmarks (the EKF and the smoother do)");
  }
  virtual bool merges_landmarks() const { return false; }

  // A direct measurement of the robot pose (a recognised revisit's): the EKF applies it as a
  // linear update, exact however far the pose moves, its landmarks following through their
  // correlations; the other filters take none (FAILED_PRECONDITION).
  virtual Status ObservePose(const PoseEstimate& /*measured*/) {
    return Status::FailedPrecondition("this filter takes no pose measurement (the EKF does)");
  }

  virtual PoseEstimate pose() const = 0;
  virtual std::vector<LandmarkEstimate> landmarks() const = 0;
  virtual std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const = 0;
  virtual int landmark_count() const = 0;

  // The landmarks changed since the last call; clears them.
  virtual LandmarkChanges TakeLandmarkChanges() = 0;

  // The input has ended: a smoother runs its last full optimization (blocking); filters have
  // nothing left to do.
  virtual void Finish() {}

  // Past poses revised since the last call (smoothers), clearing them; filters: none.
  virtual std::optional<TrajectoryRevision> TakeTrajectoryRevision() { return std::nullopt; }

  // Robots the estimate follows, ids 0 .. robot_count() - 1.
  virtual int robot_count() const { return 1; }

  // Updates skipped as numerically unusable, so far.
  virtual int64_t skipped_updates() const { return 0; }

  // Bytes the estimate holds (state, covariance or particles, landmark bookkeeping): what a
  // session costs in memory. May walk the whole estimate; not for every step.
  virtual size_t memory_bytes() const = 0;

  // Starts the map from a saved map's landmarks (a session continuing it): each keeps its id,
  // identity, sightings, mean and covariance; a saved map keeps no cross-covariances, so they
  // start at zero. Only while the filter has no landmark (FAILED_PRECONDITION otherwise); the
  // landmarks must pass ValidateSavedLandmarks. Later landmarks get ids above the largest seeded.
  virtual Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks);

  // Moves the robot estimate to `pose` (a relocalization's result), keeping the map. Filters
  // whose landmarks are correlated with the pose refuse it (FAILED_PRECONDITION).
  virtual Status ResetPose(const PoseEstimate& pose);

  // The online calibration's estimate; none when the filter calibrates nothing.
  virtual std::optional<CalibrationEstimate> calibration() const { return std::nullopt; }

  // Adds `added` (3x3, positive semi-definite) to the pose uncertainty: extra process noise, so
  // that sightings the gate rejected can be matched again (a recovery). Particle filters spread
  // their pose particles by it. false: this filter cannot (its pose is not estimated).
  virtual bool InflatePoseCovariance(const Eigen::Matrix3d& /*added*/) { return false; }

  // Effective sample size of the pose particles (particle filters only).
  virtual std::optional<double> effective_sample_size() const { return std::nullopt; }
  // The pose particles in use (particle filters; particles.max_scan_ms adapts it).
  virtual std::optional<int> pose_particle_count() const { return std::nullopt; }

  // The whole estimate (generator state included) as bytes, and back into a filter built with
  // the same options: a session's snapshot, after which both go on bit for bit alike. false:
  // this filter cannot be saved. After a failed load the filter is to be discarded.
  virtual bool SaveState(StateWriter*) const { return false; }
  virtual Status LoadState(StateReader*) {
    return Status::FailedPrecondition("this filter cannot be loaded from a snapshot");
  }
};

// INVALID_ARGUMENT unless every landmark has a positive id, unique, a finite position and a
// finite symmetric positive semi-definite covariance, and known ids are unique.
Status ValidateSavedLandmarks(const std::vector<LandmarkEstimate>& landmarks);

void SaveChanges(const LandmarkChanges& changes, StateWriter* out);
// An id -> id map, in key order (hash order must not reach the bytes).
void SaveIdMap(const std::unordered_map<int64_t, int64_t>& map, StateWriter* out);
bool LoadIdMap(StateReader* in, std::unordered_map<int64_t, int64_t>* map);
bool LoadChanges(StateReader* in, LandmarkChanges* changes);

// SlamFilter::Update's precondition: INVALID_ARGUMENT unless every match names an observation
// of `observations` and a landmark for which `mapped(id)` holds.
Status CheckMatches(const std::vector<RangeBearing>& observations,
                    const std::vector<Match>& matches, const std::function<bool(int64_t)>& mapped);

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_SLAM_FILTER_H_
