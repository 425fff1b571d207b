#include "core/map/constellation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/common/angle.h"
#include "core/common/rigid_fit.h"

namespace rsp::core {

ConstellationIndex::ConstellationIndex(std::vector<Eigen::Vector2d> landmarks, double inlier_gate_m,
                                       double max_pair_distance_m, int max_pairs)
    : landmarks_(std::move(landmarks)), grid_(std::max(inlier_gate_m * 4, 1.0)) {
  for (size_t i = 0; i < landmarks_.size(); ++i) {
    grid_.Set(static_cast<int64_t>(i), landmarks_[i]);
  }
  // Every pair within reach, found through a coarse grid of its own.
  const double reach = max_pair_distance_m;
  LandmarkGrid coarse(std::max(reach / 2, 1.0));
  for (size_t i = 0; i < landmarks_.size(); ++i) {
    coarse.Set(static_cast<int64_t>(i), landmarks_[i]);
  }
  for (size_t i = 0; i < landmarks_.size(); ++i) {
    for (const int64_t j : coarse.Near(landmarks_[i], reach)) {
      if (j <= static_cast<int64_t>(i)) continue;
      pairs_.push_back(
          {(landmarks_[j] - landmarks_[i]).norm(), static_cast<int>(i), static_cast<int>(j)});
    }
  }
  std::sort(pairs_.begin(), pairs_.end(), [](const Pair& p, const Pair& q) {
    return p.distance < q.distance ||
           (p.distance == q.distance && (p.a < q.a || (p.a == q.a && p.b < q.b)));
  });
  if (pairs_.size() > static_cast<size_t>(max_pairs)) pairs_.resize(max_pairs);
}

ConstellationHypothesis ConstellationIndex::Score(const std::vector<Eigen::Vector2d>& points,
                                                  const Pose2& map_T_points, double gate,
                                                  std::vector<std::pair<int, int>>* inliers) const {
  ConstellationHypothesis score{map_T_points, 0, 0};
  const double gate2 = gate * gate;
  std::vector<int> hit;
  for (size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector2d w = map_T_points.TransformPoint(points[k]);
    int nearest = -1;
    double nearest2 = gate2;
    for (const int64_t id : grid_.Near(w, gate)) {
      const double d2 = (landmarks_[id] - w).squaredNorm();
      if (d2 <= nearest2) {
        nearest2 = d2;
        nearest = static_cast<int>(id);
      }
    }
    if (nearest < 0) continue;
    ++score.inliers;
    hit.push_back(nearest);
    if (inliers) inliers->emplace_back(static_cast<int>(k), nearest);
  }
  std::sort(hit.begin(), hit.end());
  score.landmarks = static_cast<int>(std::unique(hit.begin(), hit.end()) - hit.begin());
  return score;
}

ConstellationMatch ConstellationIndex::Match(const std::vector<Eigen::Vector2d>& points,
                                             const ConstellationOptions& options,
                                             Random* random) const {
  ConstellationMatch match;
  const int n = static_cast<int>(points.size());
  if (n < 2 || pairs_.empty()) return match;
  ConstellationHypothesis& best = match.best;
  ConstellationHypothesis& runner_up = match.runner_up;
  const auto distinct = [&](const Pose2& p, const Pose2& q) {
    return (p.translation() - q.translation()).norm() > 2 * options.inlier_gate_m ||
           std::abs(WrapAngle(p.theta - q.theta)) > options.distinct_rotation_rad;
  };
  const auto better = [](const ConstellationHypothesis& a, const ConstellationHypothesis& b) {
    return a.landmarks > b.landmarks || (a.landmarks == b.landmarks && a.inliers > b.inliers);
  };
  std::uniform_int_distribution<int> first(0, n - 1), second(0, n - 2);
  for (int draw = 0; draw < options.draws; ++draw) {
    const int i = first(*random);
    int j = second(*random);
    if (j >= i) ++j;
    const Eigen::Vector2d pi = points[i], pj = points[j];
    const double d = (pj - pi).norm();
    if (d < 2 * options.pair_tolerance_m) continue;  // Too short to fix a heading.
    const auto lo =
        std::lower_bound(pairs_.begin(), pairs_.end(), d - options.pair_tolerance_m,
                         [](const Pair& pair, double value) { return pair.distance < value; });
    const auto hi =
        std::upper_bound(lo, pairs_.end(), d + options.pair_tolerance_m,
                         [](double value, const Pair& pair) { return value < pair.distance; });
    if (lo == hi) continue;
    const Pair& pair = *(lo + std::uniform_int_distribution<long>(0, hi - lo - 1)(*random));
    const bool swap = std::uniform_int_distribution<int>(0, 1)(*random) == 1;
    const Eigen::Vector2d ma = landmarks_[swap ? pair.b : pair.a];
    const Eigen::Vector2d mb = landmarks_[swap ? pair.a : pair.b];
    const double angle =
        std::atan2((mb - ma).y(), (mb - ma).x()) - std::atan2((pj - pi).y(), (pj - pi).x());
    const Eigen::Vector2d t = ma - Eigen::Rotation2Dd(angle) * pi;
    const ConstellationHypothesis h =
        Score(points, {t.x(), t.y(), WrapAngle(angle)}, options.inlier_gate_m, nullptr);
    if (better(h, best)) {
      if (distinct(h.map_T_points, best.map_T_points)) runner_up = best;
      best = h;
    } else if (better(h, runner_up) && distinct(h.map_T_points, best.map_T_points)) {
      runner_up = h;
    }
  }
  return match;
}

ConstellationIndex::FitQuality ConstellationIndex::Quality(
    const std::vector<Eigen::Vector2d>& points, const std::vector<std::pair<int, int>>& inliers,
    const Pose2& map_T_points) const {
  const double n = static_cast<double>(inliers.size());
  double residual2 = 0, spread2 = 0;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const auto& [k, m] : inliers) centre += landmarks_[m] / n;
  for (const auto& [k, m] : inliers) {
    residual2 += (map_T_points.TransformPoint(points[k]) - landmarks_[m]).squaredNorm() / n;
    spread2 += (landmarks_[m] - centre).squaredNorm() / n;
  }
  return {std::sqrt(residual2), std::sqrt(spread2)};
}

Pose2 ConstellationIndex::Refine(const std::vector<Eigen::Vector2d>& points,
                                 const ConstellationHypothesis& hypothesis, double gate) const {
  std::vector<std::pair<int, int>> inliers;
  Score(points, hypothesis.map_T_points, gate, &inliers);
  std::vector<Eigen::Vector2d> from, to;
  for (const auto& [k, m] : inliers) {
    from.push_back(points[k]);
    to.push_back(landmarks_[m]);
  }
  const Pose2 fitted = FitRigid2d(from, to);
  if (Score(points, fitted, gate, nullptr).landmarks < hypothesis.landmarks) {
    return hypothesis.map_T_points;
  }
  return fitted;
}

}  // namespace rsp::core
