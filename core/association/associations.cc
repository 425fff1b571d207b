#include "core/association/associations.h"

#include <Eigen/Dense>
#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_set>

#include "core/common/angle.h"
#include "core/common/enum_names.h"
#include "core/common/validate.h"

namespace rsp::core {

Status AssociationOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(gate_chi2, "association.gate_chi2"));
  if (!(new_landmark_chi2 >= gate_chi2)) {
    return Status::InvalidArgument(
        "association.new_landmark_chi2 must be >= association.gate_chi2");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(search_radius_m, "association.search_radius_m"));
  RSP_RETURN_IF_ERROR(CheckCount(joint_max_nodes, 1, 1000000, "association.joint_max_nodes"));
  return Status::Ok();
}

Eigen::Vector2d Innovation(const RangeBearing& observation, const Eigen::Vector2d& z_hat) {
  return {observation.range - z_hat.x(), WrapAngle(observation.bearing - z_hat.y())};
}

Eigen::Vector2d WhitenedInnovation(const RangeBearing& observation,
                                   const LandmarkPrediction& prediction) {
  const Eigen::Matrix2d S = prediction.covariance + observation.covariance;
  const Eigen::LLT<Eigen::Matrix2d> llt(S);
  if (llt.info() != Eigen::Success) return Eigen::Vector2d::Zero();
  return llt.matrixL().solve(Innovation(observation, prediction.z_hat));
}

double MahalanobisDistance2(const RangeBearing& observation, const LandmarkPrediction& prediction) {
  const Eigen::Vector2d innovation = Innovation(observation, prediction.z_hat);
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
  std::vector<Match> nearest(observations.size(), {0, 0, std::numeric_limits<double>::infinity()});
  for (size_t i = 0; i < observations.size(); ++i) {
    for (const auto& prediction : predictions) {
      const double d2 = MahalanobisDistance2(observations[i], prediction);
      if (d2 < nearest[i].distance2) nearest[i] = {static_cast<int>(i), prediction.landmark_id, d2};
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
    if (observation_used[i]) continue;
    if (nearest[i].distance2 > options_.new_landmark_chi2) {
      result.unmatched.push_back(static_cast<int>(i));
    } else {
      result.rejected.push_back(nearest[i]);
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
      if (d2 < gate_chi2_) {
        result.matches.push_back({static_cast<int>(i), *landmark, d2});
      } else {
        result.rejected.push_back({static_cast<int>(i), *landmark, d2});
      }
    } else {
      result.unmatched.push_back(static_cast<int>(i));
    }
  }
  return result;
}

JointPrediction LandmarkMapView::PredictJointObservation(
    const std::vector<int64_t>& landmark_ids) const {
  const int n = static_cast<int>(landmark_ids.size());
  JointPrediction joint{Eigen::VectorXd(2 * n), Eigen::MatrixXd::Zero(2 * n, 2 * n)};
  for (int k = 0; k < n; ++k) {
    const LandmarkPrediction prediction = PredictObservation(landmark_ids[k]);
    joint.z_hat.segment<2>(2 * k) = prediction.z_hat;
    joint.covariance.block<2, 2>(2 * k, 2 * k) = prediction.covariance;
  }
  return joint;
}

namespace {

// Branch and bound over the observations in order: each takes one of its candidate landmarks
// (if the pairing stays jointly compatible) or none.
class JointSearch {
 public:
  JointSearch(const std::vector<RangeBearing>& observations,
              const std::vector<std::vector<int>>& candidates, const JointPrediction& joint,
              const JointCompatibilityAssociation& association, int max_nodes)
      : observations_(observations),
        candidates_(candidates),
        joint_(joint),
        association_(association),
        max_nodes_(max_nodes),
        current_(observations.size(), -1),
        best_(current_),
        taken_(joint.z_hat.size() / 2, false),
        pairable_after_(observations.size() + 1, 0) {
    for (size_t i = observations.size(); i-- > 0;) {
      pairable_after_[i] = pairable_after_[i + 1] + (candidates[i].empty() ? 0 : 1);
    }
  }

  // The best pairing: for each observation, the index of its landmark in the joint prediction,
  // or -1.
  std::vector<int> Run() {
    Visit(0, 0, 0.0);
    return best_;
  }

 private:
  void Visit(size_t i, int pairs, double nis) {
    // The budget ends the search only after its first, greedy descent has reached a leaf.
    if (++nodes_ > max_nodes_ && reached_leaf_) return;
    if (i == observations_.size()) {
      reached_leaf_ = true;
      if (pairs > best_pairs_ || (pairs == best_pairs_ && nis < best_nis_)) {
        best_ = current_;
        best_pairs_ = pairs;
        best_nis_ = nis;
      }
      return;
    }
    if (pairs + pairable_after_[i] < best_pairs_) return;  // Cannot catch up with the best.
    for (const int landmark : candidates_[i]) {
      if (taken_[landmark]) continue;
      current_[i] = landmark;
      const double joint_nis = JointNis();
      if (joint_nis < association_.JointGate(pairs + 1)) {
        taken_[landmark] = true;
        Visit(i + 1, pairs + 1, joint_nis);
        taken_[landmark] = false;
      }
      current_[i] = -1;
    }
    // Leaving this observation out can still tie the best (with a smaller NIS) or beat it.
    if (pairs + pairable_after_[i + 1] >= best_pairs_) Visit(i + 1, pairs, nis);
  }

  // The normalised innovation squared of every pair in current_, jointly.
  double JointNis() const {
    std::vector<std::pair<size_t, int>> pairs;
    for (size_t i = 0; i < current_.size(); ++i) {
      if (current_[i] >= 0) pairs.emplace_back(i, current_[i]);
    }
    const int k = static_cast<int>(pairs.size());
    Eigen::VectorXd innovation(2 * k);
    Eigen::MatrixXd S(2 * k, 2 * k);
    for (int a = 0; a < k; ++a) {
      const RangeBearing& z = observations_[pairs[a].first];
      const int la = pairs[a].second;
      innovation.segment<2>(2 * a) = Innovation(z, joint_.z_hat.segment<2>(2 * la));
      for (int b = 0; b < k; ++b) {
        S.block<2, 2>(2 * a, 2 * b) = joint_.covariance.block<2, 2>(2 * la, 2 * pairs[b].second);
      }
      S.block<2, 2>(2 * a, 2 * a) += z.covariance;
    }
    return innovation.dot(S.ldlt().solve(innovation));
  }

  const std::vector<RangeBearing>& observations_;
  const std::vector<std::vector<int>>& candidates_;
  const JointPrediction& joint_;
  const JointCompatibilityAssociation& association_;
  const int max_nodes_;
  std::vector<int> current_, best_;
  std::vector<bool> taken_;
  std::vector<int> pairable_after_;  // Observations from i on with any candidate.
  int best_pairs_ = 0;
  double best_nis_ = std::numeric_limits<double>::infinity();
  int nodes_ = 0;
  bool reached_leaf_ = false;
};

}  // namespace

JointCompatibilityAssociation::JointCompatibilityAssociation(const AssociationOptions& options)
    : options_(options),
      confidence_(boost::math::cdf(boost::math::chi_squared(2.0), options.gate_chi2)) {
  // The joint search asks for the gate of every pairing size up to a scan's observations:
  // computed once here (Boost.Math's quantile is an iterative root find).
  joint_gates_.push_back(options_.gate_chi2);  // 0 pairs: unused.
  joint_gates_.push_back(options_.gate_chi2);
  for (int pairs = 2; pairs <= kTabulatedPairs; ++pairs) joint_gates_.push_back(Quantile(pairs));
}

double JointCompatibilityAssociation::Quantile(int pairs) const {
  return boost::math::quantile(boost::math::chi_squared(2.0 * pairs), confidence_);
}

double JointCompatibilityAssociation::JointGate(int pairs) const {
  if (pairs <= 1) return options_.gate_chi2;
  if (pairs < static_cast<int>(joint_gates_.size())) return joint_gates_[pairs];
  return Quantile(pairs);
}

Association JointCompatibilityAssociation::Associate(const std::vector<RangeBearing>& observations,
                                                     const LandmarkMapView& map) const {
  const std::vector<int64_t> near = map.LandmarksNearSensor(options_.search_radius_m);
  std::vector<LandmarkPrediction> predictions;
  for (const int64_t id : near) predictions.push_back(map.PredictObservation(id));

  // Individual compatibility; only landmarks some observation may pair with enter the search.
  std::vector<std::vector<std::pair<double, size_t>>> compatible(observations.size());
  std::vector<Match> nearest(observations.size(), {0, 0, std::numeric_limits<double>::infinity()});
  std::vector<int> joint_index(near.size(), -1);
  std::vector<int64_t> joint_ids;
  for (size_t i = 0; i < observations.size(); ++i) {
    for (size_t j = 0; j < predictions.size(); ++j) {
      const double d2 = MahalanobisDistance2(observations[i], predictions[j]);
      if (d2 < nearest[i].distance2) nearest[i] = {static_cast<int>(i), near[j], d2};
      if (d2 >= options_.gate_chi2) continue;
      compatible[i].emplace_back(d2, j);
      if (joint_index[j] < 0) {
        joint_index[j] = static_cast<int>(joint_ids.size());
        joint_ids.push_back(near[j]);
      }
    }
  }
  std::vector<std::vector<int>> candidates(observations.size());
  for (size_t i = 0; i < observations.size(); ++i) {
    std::sort(compatible[i].begin(), compatible[i].end());  // Best first: good bounds early.
    for (const auto& [d2, j] : compatible[i]) candidates[i].push_back(joint_index[j]);
  }

  const JointPrediction joint = map.PredictJointObservation(joint_ids);
  const std::vector<int> pairing =
      JointSearch(observations, candidates, joint, *this, options_.joint_max_nodes).Run();

  Association result;
  for (size_t i = 0; i < observations.size(); ++i) {
    if (pairing[i] >= 0) {
      double d2 = 0.0;
      for (const auto& [distance2, j] : compatible[i]) {
        if (joint_index[j] == pairing[i]) d2 = distance2;
      }
      result.matches.push_back({static_cast<int>(i), joint_ids[pairing[i]], d2});
    } else if (nearest[i].distance2 > options_.new_landmark_chi2) {
      result.unmatched.push_back(static_cast<int>(i));
    } else {
      result.rejected.push_back(nearest[i]);
    }
  }
  return result;
}

const char* AssociationModeName(AssociationMode mode) {
  static constexpr EnumName<AssociationMode> kNames[] = {
      {AssociationMode::kNearestNeighbour, "nearest-neighbour"},
      {AssociationMode::kKnownId, "known-id"},
      {AssociationMode::kJointCompatibility, "joint-compatibility"}};
  return NameOf(kNames, mode);
}

std::unique_ptr<DataAssociation> MakeDataAssociation(const AssociationOptions& options) {
  switch (options.mode) {
    case AssociationMode::kKnownId:
      return std::make_unique<KnownIdAssociation>(options.gate_chi2);
    case AssociationMode::kJointCompatibility:
      return std::make_unique<JointCompatibilityAssociation>(options);
    case AssociationMode::kNearestNeighbour:
      break;
  }
  return std::make_unique<NearestNeighbourAssociation>(options);
}

}  // namespace rsp::core
