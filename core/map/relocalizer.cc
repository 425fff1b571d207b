#include "core/map/relocalizer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "core/common/angle.h"
#include "core/common/rigid_fit.h"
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

Relocalizer::Relocalizer(const RelocalizationOptions& options, const ObservationModel& sensor,
                         const std::vector<LandmarkEstimate>& map, bool pose_known, uint64_t seed)
    : options_(options),
      sensor_(sensor.Clone()),
      grid_(std::max(options.inlier_gate_m * 4, 1.0)),
      random_(seed) {
  map_.reserve(map.size());
  for (const LandmarkEstimate& landmark : map) map_.push_back(landmark.position);
  for (size_t i = 0; i < map_.size(); ++i) grid_.Set(static_cast<int64_t>(i), map_[i]);
  // Every pair within reach of one window, found through a coarse grid of its own.
  const double reach = options_.max_pair_distance_m;
  LandmarkGrid coarse(std::max(reach / 2, 1.0));
  for (size_t i = 0; i < map_.size(); ++i) coarse.Set(static_cast<int64_t>(i), map_[i]);
  for (size_t i = 0; i < map_.size(); ++i) {
    for (const int64_t j : coarse.Near(map_[i], reach)) {
      if (j <= static_cast<int64_t>(i)) continue;
      pairs_.push_back({(map_[j] - map_[i]).norm(), static_cast<int>(i), static_cast<int>(j)});
    }
  }
  std::sort(pairs_.begin(), pairs_.end(), [](const Pair& p, const Pair& q) {
    return p.distance < q.distance ||
           (p.distance == q.distance && (p.a < q.a || (p.a == q.a && p.b < q.b)));
  });
  if (pairs_.size() > static_cast<size_t>(options_.max_pairs)) pairs_.resize(options_.max_pairs);
  if (pose_known) {
    status_.state = LocalizationState::kLocked;
    status_.last_event = "started at the given pose";
  } else {
    status_.last_event = "searching: no initial pose";
  }
}

Relocalizer::Hypothesis Relocalizer::Score(const Pose2& map_T_odometry,
                                           std::vector<std::pair<int, int>>* inliers) const {
  Hypothesis score{map_T_odometry, 0, 0};
  const double gate2 = options_.inlier_gate_m * options_.inlier_gate_m;
  std::vector<int> landmarks;
  for (size_t k = 0; k < window_points_.size(); ++k) {
    const Eigen::Vector2d w = map_T_odometry.TransformPoint(window_points_[k]);
    int nearest = -1;
    double nearest2 = gate2;
    for (const int64_t id : grid_.Near(w, options_.inlier_gate_m)) {
      const double d2 = (map_[id] - w).squaredNorm();
      if (d2 <= nearest2) {
        nearest2 = d2;
        nearest = static_cast<int>(id);
      }
    }
    if (nearest < 0) continue;
    ++score.inliers;
    landmarks.push_back(nearest);
    if (inliers) inliers->emplace_back(static_cast<int>(k), nearest);
  }
  std::sort(landmarks.begin(), landmarks.end());
  score.landmarks =
      static_cast<int>(std::unique(landmarks.begin(), landmarks.end()) - landmarks.begin());
  return score;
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
  if (n < options_.min_inliers || pairs_.empty()) return std::nullopt;

  Hypothesis best, runner_up;
  const auto distinct = [&](const Pose2& p, const Pose2& q) {
    return (p.translation() - q.translation()).norm() > 2 * options_.inlier_gate_m ||
           std::abs(WrapAngle(p.theta - q.theta)) > 0.1;
  };
  std::uniform_int_distribution<int> first(0, n - 1), second(0, n - 2);
  for (int draw = 0; draw < options_.hypotheses_per_scan; ++draw) {
    const int i = first(random_);
    int j = second(random_);
    if (j >= i) ++j;
    const Eigen::Vector2d pi = window_points_[i], pj = window_points_[j];
    const double d = (pj - pi).norm();
    if (d < 2 * options_.pair_tolerance_m) continue;  // Too short to fix a heading.
    const auto lo =
        std::lower_bound(pairs_.begin(), pairs_.end(), d - options_.pair_tolerance_m,
                         [](const Pair& pair, double value) { return pair.distance < value; });
    const auto hi =
        std::upper_bound(lo, pairs_.end(), d + options_.pair_tolerance_m,
                         [](double value, const Pair& pair) { return value < pair.distance; });
    if (lo == hi) continue;
    const Pair& pair = *(lo + std::uniform_int_distribution<long>(0, hi - lo - 1)(random_));
    const bool swap = std::uniform_int_distribution<int>(0, 1)(random_) == 1;
    const Eigen::Vector2d ma = map_[swap ? pair.b : pair.a], mb = map_[swap ? pair.a : pair.b];
    const double angle =
        std::atan2((mb - ma).y(), (mb - ma).x()) - std::atan2((pj - pi).y(), (pj - pi).x());
    const Eigen::Vector2d t = ma - Eigen::Rotation2Dd(angle) * pi;
    const Hypothesis h = Score({t.x(), t.y(), WrapAngle(angle)}, nullptr);
    const auto better = [](const Hypothesis& a, const Hypothesis& b) {
      return a.landmarks > b.landmarks || (a.landmarks == b.landmarks && a.inliers > b.inliers);
    };
    if (better(h, best)) {
      if (distinct(h.map_T_odometry, best.map_T_odometry)) runner_up = best;
      best = h;
    } else if (better(h, runner_up) && distinct(h.map_T_odometry, best.map_T_odometry)) {
      runner_up = h;
    }
  }
  if (best.landmarks < options_.min_inliers || best.inliers < options_.min_inlier_share * n ||
      best.landmarks < runner_up.landmarks + options_.ambiguity_margin) {
    return std::nullopt;
  }

  // Refined over every observation the best pose put on a landmark.
  std::vector<std::pair<int, int>> inliers;
  Score(best.map_T_odometry, &inliers);
  std::vector<Eigen::Vector2d> from, to;
  for (const auto& [k, m] : inliers) {
    from.push_back(window_points_[k]);
    to.push_back(map_[m]);
  }
  Pose2 map_T_odometry = FitRigid2d(from, to);
  if (Score(map_T_odometry, nullptr).landmarks < best.landmarks) {
    map_T_odometry = best.map_T_odometry;
  }
  double residual2 = 0, spread2 = 0;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const auto& point : to) centre += point / static_cast<double>(to.size());
  for (size_t k = 0; k < from.size(); ++k) {
    residual2 += (map_T_odometry.TransformPoint(from[k]) - to[k]).squaredNorm() / from.size();
    spread2 += (to[k] - centre).squaredNorm() / from.size();
  }
  // Conservative: the filter tightens it within a few scans.
  const double position_sigma = std::max(std::sqrt(residual2), options_.pair_tolerance_m);
  const double heading_sigma = position_sigma / std::max(std::sqrt(spread2), 1.0);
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
