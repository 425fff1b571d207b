#include "core/map/revisit_recognizer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <boost/math/distributions/binomial.hpp>
#include <cmath>
#include <cstdio>
#include <unordered_set>

#include "core/common/angle.h"
#include "core/common/validate.h"

namespace rsp::core {

Status RevisitOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckCount(window_scans, 1, 1000, "revisits.window_scans"));
  RSP_RETURN_IF_ERROR(CheckCount(min_unexplained, 1, 100000, "revisits.min_unexplained"));
  RSP_RETURN_IF_ERROR(CheckCount(draws, 1, 100000, "revisits.draws"));
  RSP_RETURN_IF_ERROR(CheckCount(min_support, 3, 1000, "revisits.min_support"));
  RSP_RETURN_IF_ERROR(CheckCount(min_gain, 1, 1000, "revisits.min_gain"));
  RSP_RETURN_IF_ERROR(CheckCount(ambiguity_margin, 1, 1000, "revisits.ambiguity_margin"));
  RSP_RETURN_IF_ERROR(CheckCount(max_candidates, 3, 100000, "revisits.max_candidates"));
  const auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(recent_s) || !positive(pair_tolerance_m) || !positive(inlier_gate_m) ||
      !positive(max_correction_m) || !positive(max_correction_rad) ||
      !(min_support_share >= 0 && min_support_share <= 1) ||
      !(std::isfinite(search_radius_m) && search_radius_m >= 0)) {
    return Status::InvalidArgument(
        "revisits: recent_s, pair_tolerance_m, inlier_gate_m, max_correction_m and "
        "max_correction_rad must be positive and finite, search_radius_m finite and not "
        "negative, min_support_share in [0, 1]");
  }
  if (!(max_false_match_probability > 0 && max_false_match_probability < 1)) {
    return Status::InvalidArgument("revisits.max_false_match_probability must lie in (0, 1)");
  }
  return Status::Ok();
}

namespace {

// The distinct objects among the points (the same post seen in many scans is one), each the
// mean of the points within `gate` of its first: what the constellation is matched by (a
// window of 50 scans holds each post tens of times).
std::vector<Eigen::Vector2d> DistinctObjects(const std::vector<Eigen::Vector2d>& points,
                                             double gate) {
  std::vector<Eigen::Vector2d> firsts, sums;
  std::vector<int> counts;
  for (const Eigen::Vector2d& point : points) {
    size_t k = 0;
    while (k < firsts.size() && (firsts[k] - point).squaredNorm() > gate * gate) ++k;
    if (k == firsts.size()) {
      firsts.push_back(point);
      sums.push_back(Eigen::Vector2d::Zero());
      counts.push_back(0);
    }
    sums[k] += point;
    ++counts[k];
  }
  for (size_t k = 0; k < sums.size(); ++k) sums[k] /= counts[k];
  return sums;
}

// The chance that some draw of `draws` puts `landmarks` of `points` distinct points on
// landmarks by coincidence, each falling on one with probability `p` (two come with the draw).
double FalseMatchProbability(int landmarks, int points, double p, int draws) {
  if (landmarks <= 2 || points <= 2 || p >= 1.0) return 1.0;
  // Points closer than the gate count as one, so landmarks may outnumber them.
  const int trials = points - 2, needed = std::min(landmarks - 2, trials);
  const boost::math::binomial_distribution<double> chance(trials, p);
  const double tail = boost::math::cdf(boost::math::complement(chance, needed - 1));
  return std::min(1.0, draws * tail);
}

}  // namespace

RevisitRecognizer::RevisitRecognizer(const RevisitOptions& options, const ObservationModel& sensor,
                                     uint64_t seed)
    : options_(options), sensor_(sensor.Clone()), random_(seed) {}

bool RevisitRecognizer::Recent(int64_t landmark_id, double time) {
  const auto [it, first] = first_matched_.try_emplace(landmark_id, time);
  return first || time - it->second < options_.recent_s;
}

std::optional<Revisit> RevisitRecognizer::Observe(double time,
                                                  const std::vector<RangeBearing>& observations,
                                                  const Association& association,
                                                  const SlamFilter& filter) {
  WindowScan scan;
  scan.time = time;
  for (const RangeBearing& z : observations) {
    scan.points.push_back(sensor_->Invert(odometry_pose_, {z.range, z.bearing}, nullptr, nullptr));
  }
  scan.unexplained = static_cast<int>(association.unmatched.size());
  for (const Match& match : association.matches)
    scan.unexplained += Recent(match.landmark_id, time);
  unexplained_ += scan.unexplained;
  window_.push_back(std::move(scan));
  while (static_cast<int>(window_.size()) > options_.window_scans) {
    unexplained_ -= window_.front().unexplained;
    window_.pop_front();
  }
  if (unexplained_ < options_.min_unexplained) return std::nullopt;
  return Search(time, filter);
}

std::optional<Revisit> RevisitRecognizer::Search(double time, const SlamFilter& filter) {
  ++counts_.searches;
  const Pose2 robot = filter.pose().pose;
  // The candidates: old landmarks near the robot, the nearest first.
  struct Candidate {
    double distance2;
    int64_t id;
    Eigen::Vector2d position;
  };
  std::vector<Candidate> near;
  std::vector<std::pair<int64_t, Eigen::Vector2d>> recent;
  for (const int64_t id : filter.LandmarksNearSensor(options_.search_radius_m)) {
    const std::optional<LandmarkEstimate> landmark = filter.landmark(id);
    if (!landmark) continue;
    if (Recent(id, time)) {
      recent.emplace_back(id, landmark->position);
      continue;
    }
    near.push_back(
        {(landmark->position - robot.translation()).squaredNorm(), id, landmark->position});
  }
  std::sort(near.begin(), near.end(), [](const Candidate& a, const Candidate& b) {
    return a.distance2 < b.distance2 || (a.distance2 == b.distance2 && a.id < b.id);
  });
  if (near.size() > static_cast<size_t>(options_.max_candidates)) {
    near.resize(options_.max_candidates);
  }
  if (static_cast<int>(near.size()) < options_.min_support) return std::nullopt;
  std::vector<Eigen::Vector2d> positions;
  for (const Candidate& candidate : near) positions.push_back(candidate.position);

  std::vector<Eigen::Vector2d> seen;
  for (const WindowScan& scan : window_) {
    seen.insert(seen.end(), scan.points.begin(), scan.points.end());
  }
  const double gate = options_.inlier_gate_m;
  const std::vector<Eigen::Vector2d> points = DistinctObjects(seen, gate);
  // Pairs no longer than the window's extent are all a draw can use.
  Eigen::AlignedBox2d extent;
  for (const Eigen::Vector2d& point : points) extent.extend(point);
  const double reach = extent.diagonal().norm() + options_.pair_tolerance_m;
  const ConstellationIndex index(positions, gate, reach, 1000000);
  const ConstellationMatch match =
      index.Match(points, {options_.pair_tolerance_m, gate, options_.draws}, &random_);
  const Pose2 map_T_odometry = robot.Compose(odometry_pose_.Inverse());
  const ConstellationHypothesis current = index.Score(points, map_T_odometry, gate, nullptr);

  const ConstellationHypothesis& best = match.best;
  if (best.landmarks < options_.min_support ||
      best.landmarks < current.landmarks + options_.min_gain) {
    return std::nullopt;  // Nothing better than the estimate: not a revisit.
  }
  // The chance that a landmark lies within the gate of a random point: the candidates spread
  // over the box they span.
  Eigen::AlignedBox2d spread;
  for (const Eigen::Vector2d& position : positions) spread.extend(position);
  const Eigen::Vector2d sides = spread.sizes().array() + 2 * gate;
  const double on_one = std::min(1.0, positions.size() * M_PI * gate * gate / sides.prod());
  const int distinct = static_cast<int>(points.size());
  const double false_match =
      FalseMatchProbability(best.landmarks, distinct, on_one, options_.draws);
  const Pose2 corrected_T_odometry = index.Refine(points, best, gate);
  const Pose2 map_correction = corrected_T_odometry.Compose(map_T_odometry.Inverse());
  const Pose2 corrected = map_correction.Compose(robot);
  const double correction_m = (corrected.translation() - robot.translation()).norm();
  const double correction_rad = WrapAngle(corrected.theta - robot.theta);
  if (best.landmarks < match.runner_up.landmarks + options_.ambiguity_margin ||
      best.landmarks < options_.min_support_share * distinct ||
      false_match > options_.max_false_match_probability ||
      correction_m > options_.max_correction_m ||
      std::abs(correction_rad) > options_.max_correction_rad) {
    ++counts_.refused_ambiguous;
    return std::nullopt;
  }

  Revisit revisit;
  revisit.pose.pose = corrected;
  {
    // Conservative, as the relocalizer's: the residual of the fit, at least half the gate.
    std::vector<std::pair<int, int>> fitted;
    index.Score(points, corrected_T_odometry, gate, &fitted);
    const ConstellationIndex::FitQuality fit = index.Quality(points, fitted, corrected_T_odometry);
    const double position_sigma = std::max(fit.rms_residual_m, gate / 2);
    const double heading_sigma = position_sigma / std::max(fit.rms_spread_m, 1.0);
    revisit.pose.covariance =
        Eigen::Vector3d(position_sigma * position_sigma, position_sigma * position_sigma,
                        heading_sigma * heading_sigma)
            .asDiagonal();
  }
  revisit.correction_m = correction_m;
  revisit.correction_rad = correction_rad;

  // The current scan's observations on old landmarks, one observation per landmark.
  std::vector<std::pair<int, int>> inliers;
  index.Score(window_.back().points, corrected_T_odometry, gate, &inliers);
  std::unordered_set<int> taken;
  for (const auto& [k, m] : inliers) {
    if (!taken.insert(m).second) continue;
    revisit.matches.push_back({k, near[m].id});
  }
  // Recent landmarks the correction puts on old ones: the same posts mapped again.
  taken.clear();
  inliers.clear();
  std::vector<Eigen::Vector2d> moved;
  for (const auto& [id, position] : recent) {
    moved.push_back(map_correction.TransformPoint(position));
  }
  index.Score(moved, Pose2(), gate, &inliers);
  for (const auto& [k, m] : inliers) {
    if (!taken.insert(m).second) continue;
    revisit.doubles.emplace_back(near[m].id, recent[k].first);
  }
  char text[320];
  std::snprintf(text, sizeof text,
                "revisit recognised at t = %.2f s: %d old landmarks (the estimate explained %d, "
                "the next best pose %d; chance of a coincidence %.1e); the pose moves %.2f m, "
                "%.3f rad; %zu recent landmarks are doubles",
                time, best.landmarks, current.landmarks, match.runner_up.landmarks, false_match,
                revisit.correction_m, revisit.correction_rad, revisit.doubles.size());
  revisit.description = text;
  ++counts_.recognised;
  counts_.largest_correction_m = std::max(counts_.largest_correction_m, revisit.correction_m);
  // The window's evidence is spent; the next search needs new sightings.
  window_.clear();
  unexplained_ = 0;
  return revisit;
}

void RevisitRecognizer::SaveState(StateWriter* out) const {
  out->PutEngine(random_);
  out->PutMatrix(odometry_pose_.vector());
  out->Put<uint64_t>(window_.size());
  for (const WindowScan& scan : window_) {
    out->Put(scan.time);
    out->Put(scan.unexplained);
    out->Put<uint64_t>(scan.points.size());
    for (const auto& point : scan.points) out->PutMatrix(point);
  }
  std::vector<std::pair<int64_t, double>> first(first_matched_.begin(), first_matched_.end());
  std::sort(first.begin(), first.end());
  out->Put<uint64_t>(first.size());
  for (const auto& [id, time] : first) {
    out->Put(id);
    out->Put(time);
  }
  out->Put(counts_.searches);
  out->Put(counts_.recognised);
  out->Put(counts_.refused_ambiguous);
  out->Put(counts_.largest_correction_m);
}

bool RevisitRecognizer::LoadState(StateReader* in) {
  Eigen::Vector3d pose;
  uint64_t scans = 0;
  if (!in->GetEngine(&random_) || !in->GetMatrix(&pose) ||
      !in->GetCount(&scans, sizeof(double) + sizeof(int) + sizeof(uint64_t))) {
    return false;
  }
  odometry_pose_ = Pose2::FromVector(pose);
  window_.assign(scans, {});
  unexplained_ = 0;
  for (WindowScan& scan : window_) {
    uint64_t points = 0;
    if (!in->Get(&scan.time) || !in->Get(&scan.unexplained) ||
        !in->GetCount(&points, 2 * sizeof(double))) {
      return false;
    }
    scan.points.assign(points, Eigen::Vector2d::Zero());
    for (auto& point : scan.points) {
      if (!in->GetMatrix(&point)) return false;
    }
    unexplained_ += scan.unexplained;
  }
  uint64_t first = 0;
  if (!in->GetCount(&first, sizeof(int64_t) + sizeof(double))) return false;
  first_matched_.clear();
  for (uint64_t k = 0; k < first; ++k) {
    int64_t id = 0;
    double time = 0;
    if (!in->Get(&id) || !in->Get(&time)) return false;
    first_matched_[id] = time;
  }
  return in->Get(&counts_.searches) && in->Get(&counts_.recognised) &&
         in->Get(&counts_.refused_ambiguous) && in->Get(&counts_.largest_correction_m);
}

}  // namespace rsp::core
