#ifndef RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_
#define RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_

#include <limits>
#include <memory>

#include "core/association/data_association.h"

namespace rsp::core {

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

std::unique_ptr<DataAssociation> MakeDataAssociation(const AssociationOptions& options);

}  // namespace rsp::core

#endif  // RSP_CORE_ASSOCIATION_ASSOCIATIONS_H_
