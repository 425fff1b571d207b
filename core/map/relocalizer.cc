#include "core/map/relocalizer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "core/common/validate.h"

namespace rsp::core {

Status RelocalizationOptions::Validate() const {
  // Each a count of the work a scan may do: bounded above too (hypotheses_per_scan at 2^31 - 1
  // once kept a worker busy for good).
  RSP_RETURN_IF_ERROR(CheckCount(window_scans, 1, 1000, "relocalization.window_scans"));
  RSP_RETURN_IF_ERROR(
      CheckCount(hypotheses_per_scan, 1, 100000, "relocalization.hypotheses_per_scan"));
  RSP_RETURN_IF_ERROR(CheckCount(min_inliers, 2, 1000, "relocalization.min_inliers"));
  RSP_RETURN_IF_ERROR(CheckCount(ambiguity_margin, 0, 1000, "relocalization.ambiguity_margin"));
  RSP_RETURN_IF_ERROR(
      CheckCount(check_window_scans, 1, 10000, "relocalization.check_window_scans"));
  RSP_RETURN_IF_ERROR(
      CheckCount(min_check_observations, 1, 100000, "relocalization.min_check_observations"));
  RSP_RETURN_IF_ERROR(CheckCount(max_pairs, 1, 50000000, "relocalization.max_pairs"));
  if (!(pair_tolerance_m > 0) || !(inlier_gate_m > 0) || !(max_pair_distance_m >= 0) ||
      !std::isfinite(pair_tolerance_m) || !std::isfinite(inlier_gate_m) ||
      !std::isfinite(max_pair_distance_m)) {
    return Status::InvalidArgument(
        "relocalization: pair_tolerance_m and inlier_gate_m must be positive and finite, "
        "max_pair_distance_m finite and not negative");
  }
  if (!(min_inlier_share >= 0 && min_inlier_share <= 1) ||
      !(min_match_share >= 0 && min_match_share <= 1)) {
    return Status::InvalidArgument(
        "relocalization: min_inlier_share and min_match_share must lie in [0, 1]");
  }
  return Status::Ok();
}

namespace {

std::vector<Eigen::Vector2d> PositionsOf(const std::vector<LandmarkEstimate>& map) {
  std::vector<Eigen::Vector2d> positions;
  positions.reserve(map.size());
  for (const LandmarkEstimate& landmark : map) positions.push_back(landmark.position);
  return positions;
}

}  // namespace

Relocalizer::Relocalizer(const RelocalizationOptions& options, const ObservationModel& sensor,
                         const std::vector<LandmarkEstimate>& map, bool pose_known, uint64_t seed)
    : options_(options),
      sensor_(sensor.Clone()),
      index_(PositionsOf(map), options.inlier_gate_m, options.max_pair_distance_m,
             options.max_pairs),
      random_(seed) {
  if (pose_known) {
    status_.state = LocalizationState::kLocked;
    status_.last_event = "started at the given pose";
  } else {
    status_.last_event = "searching: no initial pose";
  }
}

std::optional<PoseEstimate> Relocalizer::Search(double time,
                                                const std::vector<RangeBearing>& observations,
                                                const Pose2& odometry_pose) {
  ++status_.searched_scans;
  for (const RangeBearing& z : observations) {
    window_points_.push_back(
        sensor_->Invert(odometry_pose, {z.range, z.bearing}, nullptr, nullptr));
  }
  window_counts_.push_back(static_cast<int>(observations.size()));
  while (static_cast<int>(window_counts_.size()) > options_.window_scans) {
    window_points_.erase(window_points_.begin(), window_points_.begin() + window_counts_.front());
    window_counts_.pop_front();
  }
  const int n = static_cast<int>(window_points_.size());
  if (n < options_.min_inliers || index_.pair_count() == 0) return std::nullopt;

  const ConstellationOptions matching{options_.pair_tolerance_m, options_.inlier_gate_m,
                                      options_.hypotheses_per_scan};
  const ConstellationMatch match = index_.Match(window_points_, matching, &random_);
  const ConstellationHypothesis& best = match.best;
  const ConstellationHypothesis& runner_up = match.runner_up;
  if (best.landmarks < options_.min_inliers || best.inliers < options_.min_inlier_share * n ||
      best.landmarks < runner_up.landmarks + options_.ambiguity_margin) {
    return std::nullopt;
  }

  // Refined over every observation the best pose put on a landmark.
  const double gate = options_.inlier_gate_m;
  const Pose2 map_T_odometry = index_.Refine(window_points_, best, gate);
  std::vector<std::pair<int, int>> inliers;
  index_.Score(window_points_, best.map_T_points, gate, &inliers);
  const ConstellationIndex::FitQuality fit =
      index_.Quality(window_points_, inliers, map_T_odometry);
  // Conservative: the filter tightens it within a few scans.
  const double position_sigma = std::max(fit.rms_residual_m, options_.pair_tolerance_m);
  const double heading_sigma = position_sigma / std::max(fit.rms_spread_m, 1.0);
  PoseEstimate found;
  found.pose = map_T_odometry.Compose(odometry_pose);
  found.covariance.diagonal() << position_sigma * position_sigma, position_sigma * position_sigma,
      heading_sigma * heading_sigma;

  status_.state = LocalizationState::kLocked;
  ++status_.locks;
  if (!status_.first_lock_time) {
    status_.first_lock_time = time;
    status_.scans_until_first_lock = status_.searched_scans;
  }
  status_.last_lock_time = time;
  char event[256];
  std::snprintf(event, sizeof event,
                "locked on at t = %.2f s: %d of %d observations of the last %zu scans on %d map "
                "landmarks (the next best pose: %d landmarks)",
                time, best.inliers, n, window_counts_.size(), best.landmarks, runner_up.landmarks);
  status_.last_event = event;
  window_points_.clear();
  window_counts_.clear();
  checks_.clear();
  check_sums_ = {};
  return found;
}

bool Relocalizer::Check(double time, int observations, int expected, int matched) {
  const CheckCounts counts{observations, expected, matched};
  checks_.push_back(counts);
  check_sums_.observations += observations;
  check_sums_.expected += expected;
  check_sums_.matched += matched;
  while (static_cast<int>(checks_.size()) > options_.check_window_scans) {
    check_sums_.observations -= checks_.front().observations;
    check_sums_.expected -= checks_.front().expected;
    check_sums_.matched -= checks_.front().matched;
    checks_.pop_front();
  }
  if (static_cast<int>(checks_.size()) < options_.check_window_scans) return true;
  const CheckCounts& sums = check_sums_;
  const bool wrong =
      sums.expected >= options_.min_check_observations &&
      std::min(sums.matched, sums.expected) < options_.min_match_share * sums.expected;
  const bool off_map = sums.expected < options_.min_check_observations &&
                       sums.observations >= options_.min_check_observations &&
                       sums.matched < options_.min_match_share * sums.observations;
  if (!wrong && !off_map) return true;
  status_.state = LocalizationState::kSearching;
  char event[256];
  if (wrong) {
    ++status_.lost_locks;
    std::snprintf(event, sizeof event,
                  "lock lost at t = %.2f s: %d of %d map landmarks expected in view were seen "
                  "over the last %zu scans: a wrong lock; searching again",
                  time, sums.matched, sums.expected, checks_.size());
  } else {
    ++status_.off_map_searches;
    std::snprintf(event, sizeof event,
                  "searching at t = %.2f s: %d observations over the last %zu scans and the "
                  "estimate sees no mapped landmark (%d expected): off the map, or back on it "
                  "after drifting",
                  time, sums.observations, checks_.size(), sums.expected);
  }
  status_.last_event = event;
  checks_.clear();
  check_sums_ = {};
  return false;
}

void Relocalizer::SaveState(StateWriter* out) const {
  out->PutEngine(random_);
  out->Put<uint64_t>(window_points_.size());
  for (const auto& point : window_points_) out->PutMatrix(point);
  out->Put<uint64_t>(window_counts_.size());
  for (const int count : window_counts_) out->Put(count);
  out->Put<uint64_t>(checks_.size());
  for (const CheckCounts& counts : checks_) {
    out->Put(counts.observations);
    out->Put(counts.expected);
    out->Put(counts.matched);
  }
  out->Put(static_cast<uint8_t>(status_.state));
  out->Put(status_.locks);
  out->Put(status_.lost_locks);
  out->Put(status_.off_map_searches);
  out->Put(status_.searched_scans);
  out->PutOptional(status_.first_lock_time);
  out->PutOptional(status_.last_lock_time);
  out->Put(status_.scans_until_first_lock);
  out->Put(status_.last_event);
}

bool Relocalizer::LoadState(StateReader* in) {
  uint64_t points = 0, counts = 0, checks = 0;
  if (!in->GetEngine(&random_) || !in->GetCount(&points, 2 * sizeof(double))) return false;
  window_points_.assign(points, Eigen::Vector2d::Zero());
  for (auto& point : window_points_) {
    if (!in->GetMatrix(&point)) return false;
  }
  if (!in->GetCount(&counts, sizeof(int))) return false;
  window_counts_.assign(counts, 0);
  uint64_t counted = 0;
  for (int& count : window_counts_) {
    if (!in->Get(&count) || count < 0) return false;
    counted += static_cast<uint64_t>(count);
  }
  if (counted != points || !in->GetCount(&checks, 3 * sizeof(int))) return false;
  checks_.assign(checks, {});
  check_sums_ = {};
  for (CheckCounts& counts : checks_) {
    if (!in->Get(&counts.observations) || !in->Get(&counts.expected) || !in->Get(&counts.matched)) {
      return false;
    }
    check_sums_.observations += counts.observations;
    check_sums_.expected += counts.expected;
    check_sums_.matched += counts.matched;
  }
  uint8_t state = 0;
  if (!in->Get(&state) || state > 1) {
    return false;
  }
  status_.state = static_cast<LocalizationState>(state);
  return in->Get(&status_.locks) && in->Get(&status_.lost_locks) &&
         in->Get(&status_.off_map_searches) && in->Get(&status_.searched_scans) &&
         in->GetOptional(&status_.first_lock_time) && in->GetOptional(&status_.last_lock_time) &&
         in->Get(&status_.scans_until_first_lock) && in->Get(&status_.last_event);
}

}  // namespace rsp::core
