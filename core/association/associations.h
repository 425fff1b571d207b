#ifndef RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_
#define RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_

#include <limits>
#include <memory>
#include <vector>

#include "core/association/data_association.h"

namespace rsp::core {

// The innovation z - z_hat over (range, bearing), the bearing wrapped to (-pi, pi].
Eigen::Vector2d Innovation(const RangeBearing& observation, const Eigen::Vector2d& z_hat);

// L^-1 (z - z_hat) with S = HPH^T + R = L L^T: unit covariance when the filter is consistent;
// its squared norm is the squared Mahalanobis distance (the NIS).
Eigen::Vector2d WhitenedInnovation(const RangeBearing& observation,
                                   const LandmarkPrediction& prediction);

// Squared Mahalanobis distance of the innovation z - z_hat (bearing wrapped) under S = HPH^T + R.
double MahalanobisDistance2(const RangeBearing& observation, const LandmarkPrediction& prediction);

// Nearest neighbour on the Mahalanobis distance with a chi-square gate and mutual exclusion
// within a scan: candidate pairs are taken in order of distance and each observation and each
// landmark is used at most once (a greedy global nearest neighbour).
class NearestNeighbourAssociation : public DataAssociation {
 public:
  explicit NearestNeighbourAssociation(const AssociationOptions& options) : options_(options) {}
  Association Associate(const std::vector<RangeBearing>& observations,
                        const LandmarkMapView& map) const override;

 private:
  AssociationOptions options_;
};

// For datasets that name their landmarks: an observation matches the landmark with its identity
// or starts a new one. Observations without an identity, and those whose innovation falls
// outside the chi-square gate (outliers), are not used.
class KnownIdAssociation : public DataAssociation {
 public:
  explicit KnownIdAssociation(double gate_chi2 = std::numeric_limits<double>::infinity())
      : gate_chi2_(gate_chi2) {}
  Association Associate(const std::vector<RangeBearing>& observations,
                        const LandmarkMapView& map) const override;

 private:
  double gate_chi2_;
};

// Joint compatibility branch and bound (Neira & Tardos, IEEE T-RA 17(6), 2001). Among the
// pairings of observations with individually compatible landmarks (gate_chi2), the one with
// the most pairs whose joint innovation passes a chi-square test at 2k dof, at the confidence
// of gate_chi2 (ties: the smaller joint NIS). The joint test sees the robot pose error that all
// pairs share, which nearest neighbour cannot: a pose offset that makes each observation look
// closest to the wrong landmark is rejected as a whole. New landmarks as nearest neighbour.
class JointCompatibilityAssociation : public DataAssociation {
 public:
  explicit JointCompatibilityAssociation(const AssociationOptions& options);
  Association Associate(const std::vector<RangeBearing>& observations,
                        const LandmarkMapView& map) const override;

  // The joint gate for k pairs (2k dof); k = 1 gives gate_chi2.
  double JointGate(int pairs) const;

 private:
  static constexpr int kTabulatedPairs = 64;
  double Quantile(int pairs) const;  // The chi-square quantile at 2 pairs dof, confidence_.

  AssociationOptions options_;
  double confidence_;                // P(X < gate_chi2) for X ~ chi-square(2).
  std::vector<double> joint_gates_;  // JointGate(k) for k <= kTabulatedPairs.
};

std::unique_ptr<DataAssociation> MakeDataAssociation(const AssociationOptions& options);

}  // namespace rsp::core

#endif  // RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_
