#ifndef RSP_CORE_ASSOCIATION_DATA_ASSOCIATION_H_
#define RSP_CORE_ASSOCIATION_DATA_ASSOCIATION_H_

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/common/status.h"
#include "core/sensor/measurements.h"

namespace rsp::core {

// A mapped landmark's predicted measurement: z_hat = h(x) and H P H^T (2x2), without the
// observation's own noise R, which the association adds per observation.
struct LandmarkPrediction {
  int64_t landmark_id = 0;
  Eigen::Vector2d z_hat = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
};

// Several landmarks' predicted measurements at once, for joint compatibility: z_hat stacked as
// (range, bearing) pairs in the order asked, and their joint covariance H P H^T (2n x 2n), whose
// off-diagonal blocks carry the correlation through the shared robot pose.
struct JointPrediction {
  Eigen::VectorXd z_hat;
  Eigen::MatrixXd covariance;
};

// What the association may ask of the current map estimate (implemented by each filter).
class LandmarkMapView {
 public:
  virtual ~LandmarkMapView() = default;
  // Ids of landmarks whose estimated position is within `radius` of the sensor.
  virtual std::vector<int64_t> LandmarksNearSensor(double radius) const = 0;
  // The mapped landmark carrying a dataset identity, if any.
  virtual std::optional<int64_t> FindByKnownId(int64_t known_id) const = 0;
  // Prediction of one mapped landmark's measurement from the current state.
  virtual LandmarkPrediction PredictObservation(int64_t landmark_id) const = 0;
  // Predictions of several landmarks with their cross-covariances. This default knows no
  // correlations (block diagonal): filters that keep them (EKF) override it.
  virtual JointPrediction PredictJointObservation(const std::vector<int64_t>& landmark_ids) const;
};

struct Match {
  int observation = 0;  // Index into the scan's observations.
  int64_t landmark_id = 0;
  double distance2 = 0.0;  // Squared Mahalanobis distance of the innovation.
};

// The data association stage's output (the paper's "list of matches" and "list of previously
// unobserved objects"). Observations in neither list were ambiguous and are not used; those
// of them that named a mapped landmark (known identity) or had one near (search modes) are in
// `rejected` with that landmark (the nearest by Mahalanobis distance): what the consistency
// monitor counts and a recovery sizes its inflation from.
struct Association {
  std::vector<Match> matches;
  std::vector<int> unmatched;
  std::vector<Match> rejected;
};

class DataAssociation {
 public:
  virtual ~DataAssociation() = default;
  virtual Association Associate(const std::vector<RangeBearing>& observations,
                                const LandmarkMapView& map) const = 0;
};

enum class AssociationMode { kNearestNeighbour, kKnownId, kJointCompatibility };

// "nearest-neighbour", "known-id", "joint-compatibility".
const char* AssociationModeName(AssociationMode mode);

struct AssociationOptions {
  AssociationMode mode = AssociationMode::kNearestNeighbour;
  double gate_chi2 = 9.21;          // Match gate: chi-square, 2 dof, 99 %.
  double new_landmark_chi2 = 40.0;  // New landmark only when every landmark is farther than this.
  double search_radius_m = 2.0;     // Landmarks farther than this from the sensor are not tried.
  // Joint compatibility: branch-and-bound nodes one scan may visit; past it, the best pairing
  // found so far is used (at least the first descent's: each observation's best candidate
  // that stays jointly compatible).
  int joint_max_nodes = 20000;

  Status Validate() const;
};

}  // namespace rsp::core

#endif  // RSP_CORE_ASSOCIATION_DATA_ASSOCIATION_H_
