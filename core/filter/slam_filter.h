#ifndef RSP_CORE_FILTER_SLAM_FILTER_H_
#define RSP_CORE_FILTER_SLAM_FILTER_H_

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/association/data_association.h"
#include "core/common/pose2.h"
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

// The Bayesian prediction and update stages of one SLAM algorithm over the robot pose and the
// confirmed landmarks. Everything else (extraction, association, map maintenance, timing,
// multi-rate input) is the pipeline's and shared by all algorithms.
class SlamFilter : public LandmarkMapView {
 public:
  // Moves the estimate by one motion increment taken over dt seconds.
  virtual void Predict(const Increment& increment, double dt) = 0;

  // Corrects the estimate with the matched observations of one scan, as one batched update.
  virtual void Update(const std::vector<RangeBearing>& observations,
                      const std::vector<Match>& matches) = 0;

  // Adds a landmark initialised from one observation; returns its id (ids are never reused).
  virtual int64_t AddLandmark(const RangeBearing& observation) = 0;

  // Removes a landmark and everything the estimate knew of it.
  virtual void RemoveLandmark(int64_t landmark_id) = 0;

  virtual PoseEstimate pose() const = 0;
  virtual std::vector<LandmarkEstimate> landmarks() const = 0;
  virtual int landmark_count() const = 0;

  // Bytes the estimate holds (state, covariance or particles, landmark bookkeeping): what a
  // session costs in memory. May walk the whole estimate; not for every step.
  virtual size_t memory_bytes() const = 0;

  // Effective sample size of the pose particles (particle filters only).
  virtual std::optional<double> effective_sample_size() const { return std::nullopt; }
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_SLAM_FILTER_H_
