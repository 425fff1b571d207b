#include "core/association/associations.h"

#include <Eigen/Dense>
#include <algorithm>
#include <limits>
#include <unordered_set>

#include "core/common/angle.h"
#include "core/common/validate.h"

namespace rsp::core {

Status AssociationOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(gate_chi2, "association.gate_chi2"));
  if (!(new_landmark_chi2 >= gate_chi2)) {
    return Status::InvalidArgument(
        "association.new_landmark_chi2 must be >= association.gate_chi2");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(search_radius_m, "association.search_radius_m"));
  return Status::Ok();
}

double MahalanobisDistance2(const RangeBearing& observation, const LandmarkPrediction& prediction) {
  const Eigen::Vector2d innovation(observation.range - prediction.z_hat.x(),
                                   WrapAngle(observation.bearing - prediction.z_hat.y()));
  const Eigen::Matrix2d S = prediction.covariance + observation.covariance;
  return innovation.dot(S.ldlt().solve(innovation));
}

Association NearestNeighbourAssociation::Associate(const std::vector<RangeBearing>& observations,
                                                   const LandmarkMapView& map) const {
  Association result;
  std::vector<LandmarkPrediction> predictions;
  for (const int64_t id : map.LandmarksNearSensor(options_.search_radius_m)) {
    predictions.push_back(map.PredictObservation(id));
  }
  std::vector<Match> candidates;
  std::vector<double> nearest(observations.size(), std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < observations.size(); ++i) {
    for (const auto& prediction : predictions) {
      const double d2 = MahalanobisDistance2(observations[i], prediction);
      nearest[i] = std::min(nearest[i], d2);
      if (d2 < options_.gate_chi2) {
        candidates.push_back({static_cast<int>(i), prediction.landmark_id, d2});
      }
    }
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const Match& a, const Match& b) { return a.distance2 < b.distance2; });
  std::vector<bool> observation_used(observations.size(), false);
  std::unordered_set<int64_t> landmark_used;
  for (const auto& candidate : candidates) {
    if (observation_used[candidate.observation] || landmark_used.count(candidate.landmark_id)) {
      continue;
    }
    observation_used[candidate.observation] = true;
    landmark_used.insert(candidate.landmark_id);
    result.matches.push_back(candidate);
  }
  for (size_t i = 0; i < observations.size(); ++i) {
    if (!observation_used[i] && nearest[i] > options_.new_landmark_chi2) {
      result.unmatched.push_back(static_cast<int>(i));
    }
  }
  return result;
}

Association KnownIdAssociation::Associate(const std::vector<RangeBearing>& observations,
                                          const LandmarkMapView& map) const {
  Association result;
  std::unordered_set<int64_t> seen;
  for (size_t i = 0; i < observations.size(); ++i) {
    const int64_t known_id = observations[i].known_id;
    // Two sightings of one identity in a scan: keep the first, the second is not independent.
    if (known_id == kNoKnownId || !seen.insert(known_id).second) continue;
    if (const auto landmark = map.FindByKnownId(known_id)) {
      const LandmarkPrediction prediction = map.PredictObservation(*landmark);
      const double d2 = MahalanobisDistance2(observations[i], prediction);
      // The identity is known, the reading may still be wrong (a mis-read range): outside the
      // gate it is an outlier and is used neither to match nor to start a landmark.
      if (d2 < gate_chi2_) result.matches.push_back({static_cast<int>(i), *landmark, d2});
    } else {
      result.unmatched.push_back(static_cast<int>(i));
    }
  }
  return result;
}

std::unique_ptr<DataAssociation> MakeDataAssociation(const AssociationOptions& options) {
  if (options.mode == AssociationMode::kKnownId) {
    return std::make_unique<KnownIdAssociation>(options.gate_chi2);
  }
  return std::make_unique<NearestNeighbourAssociation>(options);
}

}  // namespace rsp::core
