#include "clients/datasets/dataset_scoring.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>

#include "core/common/angle.h"

namespace rsp::clients {

std::optional<core::Pose2> InterpolatePose(const Trajectory& trajectory, double t,
                                           double max_gap_s) {
  const auto after =
      std::lower_bound(trajectory.begin(), trajectory.end(), t,
                       [](const auto& sample, double time) { return sample.first < time; });
  if (after == trajectory.end()) return std::nullopt;
  if (after->first == t) return after->second;
  if (after == trajectory.begin()) return std::nullopt;
  const auto before = after - 1;
  const double gap = after->first - before->first;
  if (gap > max_gap_s) return std::nullopt;
  const double f = (t - before->first) / gap;
  const core::Pose2& a = before->second;
  const core::Pose2& b = after->second;
  return core::Pose2{a.x + f * (b.x - a.x), a.y + f * (b.y - a.y),
                     core::WrapAngle(a.theta + f * core::WrapAngle(b.theta - a.theta))};
}

std::vector<bool> FlagGpsGlitches(const std::vector<TimedPosition>& gps, double max_speed_mps,
                                  double slack_m) {
  std::vector<bool> glitch(gps.size(), false);
  size_t good = 0;
  for (size_t i = 1; i < gps.size(); ++i) {
    const double reach = slack_m + max_speed_mps * (gps[i].time - gps[good].time);
    if ((gps[i].position - gps[good].position).norm() > reach) {
      glitch[i] = true;
    } else {
      good = i;
    }
  }
  return glitch;
}

GpsScore ScoreAgainstGps(const Trajectory& estimate, const core::Pose2& robot_T_reference,
                         const std::vector<TimedPosition>& gps, const std::vector<bool>& glitch,
                         double max_gap_s) {
  GpsScore score;
  if (estimate.empty()) return score;
  double all = 0.0, clean = 0.0, clean_sum = 0.0;
  int clean_count = 0;
  std::vector<Eigen::Vector2d> estimated, fixes;  // Without glitches, for the rigid fit.
  for (size_t i = 0; i < gps.size(); ++i) {
    if (gps[i].time < estimate.front().first || gps[i].time > estimate.back().first) continue;
    ++score.fixes;
    const auto pose = InterpolatePose(estimate, gps[i].time, max_gap_s);
    if (!pose) continue;
    const double error =
        (pose->TransformPoint(robot_T_reference.translation()) - gps[i].position).norm();
    ++score.fixes_scored;
    all += error * error;
    if (glitch[i]) {
      ++score.glitches;
      continue;
    }
    ++clean_count;
    clean += error * error;
    clean_sum += error;
    score.max_error_m = std::max(score.max_error_m, error);
    estimated.push_back(pose->TransformPoint(robot_T_reference.translation()));
    fixes.push_back(gps[i].position);
  }
  if (score.fixes_scored > 0) score.rmse_m = std::sqrt(all / score.fixes_scored);
  if (clean_count > 0) {
    score.rmse_without_glitches_m = std::sqrt(clean / clean_count);
    score.mean_error_m = clean_sum / clean_count;
  }
  if (estimated.size() >= 2) {
    const core::Pose2 fit = FitRigid2d(estimated, fixes);
    double fitted = 0.0;
    for (size_t i = 0; i < estimated.size(); ++i) {
      fitted += (fit.TransformPoint(estimated[i]) - fixes[i]).squaredNorm();
    }
    score.rmse_after_rigid_fit_m = std::sqrt(fitted / estimated.size());
    score.rigid_fit_rotation_rad = fit.theta;
  }
  // The first fix itself is usually unscored (the trajectory's first samples are apart before
  // the robot moves): the start is the first scored fix, if it is within 5 m of the first fix.
  if (estimated.size() >= 2 && (fixes.front() - gps.front().position).norm() <= 5.0) {
    const Eigen::Vector2d origin = fixes.front();
    size_t start = 1;  // The fixes within kStartAlignmentPathM of GPS path.
    for (double path = 0.0; start < fixes.size() && path <= kStartAlignmentPathM; ++start) {
      path += (fixes[start] - fixes[start - 1]).norm();
    }
    score.start_alignment_rad =
        core::FitRotationAbout(origin, {estimated.begin(), estimated.begin() + start},
                               {fixes.begin(), fixes.begin() + start});
    const core::Pose2 rotation{0.0, 0.0, score.start_alignment_rad};
    double aligned = 0.0;
    for (size_t i = 0; i < estimated.size(); ++i) {
      aligned += (origin + rotation.TransformPoint(estimated[i] - origin) - fixes[i]).squaredNorm();
    }
    score.rmse_start_aligned_m = std::sqrt(aligned / estimated.size());
  }
  return score;
}

TruthScore ScoreAgainstTruth(const Trajectory& estimate, const std::vector<TimedPose>& truth,
                             double max_gap_s) {
  TruthScore score;
  double squares = 0.0, sum = 0.0, heading_squares = 0.0;
  for (const auto& sample : truth) {
    const auto pose = InterpolatePose(estimate, sample.time, max_gap_s);
    if (!pose) continue;
    const double error = (pose->translation() - sample.pose.translation()).norm();
    const double heading = core::RadToDeg(core::WrapAngle(pose->theta - sample.pose.theta));
    ++score.samples;
    squares += error * error;
    sum += error;
    heading_squares += heading * heading;
    score.max_error_m = std::max(score.max_error_m, error);
    score.final_error_m = error;
  }
  if (score.samples > 0) {
    score.ate_rmse_m = std::sqrt(squares / score.samples);
    score.mean_error_m = sum / score.samples;
    score.heading_rmse_deg = std::sqrt(heading_squares / score.samples);
  }
  return score;
}

void ForEachSightingAtTruePose(
    const Dataset& dataset,
    const std::function<void(const core::Pose2&, const rsp::v1::RangeBearing&)>& visit) {
  Trajectory truth;
  for (const auto& sample : dataset.truth) truth.emplace_back(sample.time, sample.pose);
  for (const auto& message : dataset.messages) {
    if (!message.has_observations()) continue;
    const auto pose = InterpolatePose(truth, message.time(), kMaxEstimateGapS);
    if (!pose) continue;
    for (const auto& z : message.observations().observations()) visit(*pose, z);
  }
}

std::map<int64_t, Eigen::Vector2d> SightedLandmarkPositions(const Dataset& dataset) {
  std::map<int64_t, std::vector<double>> xs, ys;
  ForEachSightingAtTruePose(dataset, [&](const core::Pose2& pose, const rsp::v1::RangeBearing& z) {
    if (!z.has_known_id()) return;
    const Eigen::Vector2d p =
        pose.TransformPoint({z.range() * std::cos(z.bearing()), z.range() * std::sin(z.bearing())});
    xs[z.known_id()].push_back(p.x());
    ys[z.known_id()].push_back(p.y());
  });
  auto median = [](std::vector<double>& v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  std::map<int64_t, Eigen::Vector2d> positions;
  for (auto& [id, x] : xs) positions[id] = {median(x), median(ys[id])};
  return positions;
}

IdentitySwaps FindSwappedIdentities(const std::map<int64_t, Eigen::Vector2d>& positions,
                                    const std::map<int64_t, Eigen::Vector2d>& truth) {
  std::vector<std::tuple<double, int64_t, int64_t>> candidates;  // (ratio, a, b)
  for (auto a = positions.begin(); a != positions.end(); ++a) {
    if (!truth.count(a->first)) continue;
    for (auto b = std::next(a); b != positions.end(); ++b) {
      if (!truth.count(b->first)) continue;
      const Eigen::Vector2d& pa = a->second;
      const Eigen::Vector2d& pb = b->second;
      const double kept =
          (pa - truth.at(a->first)).squaredNorm() + (pb - truth.at(b->first)).squaredNorm();
      const double swapped =
          (pa - truth.at(b->first)).squaredNorm() + (pb - truth.at(a->first)).squaredNorm();
      if (4.0 * swapped < kept) candidates.emplace_back(swapped / kept, a->first, b->first);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  IdentitySwaps swaps;
  std::set<int64_t> swapped_once;
  for (const auto& [ratio, a, b] : candidates) {
    if (swapped_once.count(a) || swapped_once.count(b)) continue;
    swapped_once.insert(a);
    swapped_once.insert(b);
    swaps.emplace_back(a, b);
  }
  return swaps;
}

LandmarkScore ScoreLandmarks(const std::vector<core::LandmarkEstimate>& map,
                             const std::map<int64_t, Eigen::Vector2d>& truth,
                             const IdentitySwaps& swaps) {
  LandmarkScore score;
  score.true_landmarks = static_cast<int>(truth.size());
  // The most-seen confirmed landmark per identity.
  std::map<int64_t, const core::LandmarkEstimate*> by_identity;
  for (const auto& landmark : map) {
    if (landmark.status != core::LandmarkStatus::kConfirmed) continue;
    ++score.mapped;
    if (!truth.count(landmark.known_id)) {
      ++score.unlabelled;
      continue;
    }
    auto& best = by_identity[landmark.known_id];
    if (best) ++score.doubled;
    if (!best || landmark.sightings > best->sightings) best = &landmark;
  }

  std::map<int64_t, Eigen::Vector2d> checked = truth;
  for (const auto& [a, b] : swaps) {
    if (!checked.count(a) || !checked.count(b)) continue;
    std::swap(checked[a], checked[b]);
    score.swapped_identities.emplace_back(a, b);
  }

  std::vector<Eigen::Vector2d> estimated, expected;
  for (const auto& [id, landmark] : by_identity) {
    estimated.push_back(landmark->position);
    expected.push_back(checked.at(id));
  }
  score.scored = static_cast<int>(estimated.size());
  if (estimated.empty()) return score;
  double squares = 0.0;
  for (size_t i = 0; i < estimated.size(); ++i)
    squares += (estimated[i] - expected[i]).squaredNorm();
  score.rmse_m = std::sqrt(squares / estimated.size());
  if (estimated.size() >= 2) {
    const core::Pose2 fit = FitRigid2d(estimated, expected);
    double fitted = 0.0;
    for (size_t i = 0; i < estimated.size(); ++i) {
      const double e = (fit.TransformPoint(estimated[i]) - expected[i]).norm();
      fitted += e * e;
      score.max_fitted_error_m = std::max(score.max_fitted_error_m, e);
    }
    score.rmse_fitted_m = std::sqrt(fitted / estimated.size());
    const core::SimilarityFit similarity = core::FitSimilarity2d(estimated, expected);
    double scaled = 0.0;
    for (size_t i = 0; i < estimated.size(); ++i)
      scaled += (similarity.Apply(estimated[i]) - expected[i]).squaredNorm();
    score.rmse_after_scale_fit_m = std::sqrt(scaled / estimated.size());
    score.map_scale = similarity.scale;
  }
  return score;
}

std::vector<double> TeamAlignedAte(const std::vector<Trajectory>& estimates,
                                   const std::vector<std::vector<TimedPose>>& truths,
                                   double max_gap_s) {
  std::vector<Eigen::Vector2d> from, to;
  std::vector<size_t> whose;
  for (size_t r = 0; r < estimates.size(); ++r) {
    for (const TimedPose& truth : truths[r]) {
      const auto at = InterpolatePose(estimates[r], truth.time, max_gap_s);
      if (!at) continue;
      from.push_back(at->translation());
      to.push_back(truth.pose.translation());
      whose.push_back(r);
    }
  }
  const core::Pose2 fit = from.size() >= 2 ? FitRigid2d(from, to) : core::Pose2{};
  std::vector<double> sum(estimates.size(), 0.0);
  std::vector<int> count(estimates.size(), 0);
  for (size_t k = 0; k < from.size(); ++k) {
    sum[whose[k]] += (fit.TransformPoint(from[k]) - to[k]).squaredNorm();
    ++count[whose[k]];
  }
  std::vector<double> ate(estimates.size(), 0.0);
  for (size_t r = 0; r < ate.size(); ++r) {
    if (count[r] > 0) ate[r] = std::sqrt(sum[r] / count[r]);
  }
  return ate;
}

}  // namespace rsp::clients
