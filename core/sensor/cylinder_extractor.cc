#include "core/sensor/cylinder_extractor.h"

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "core/common/validate.h"

namespace rsp::core {

Status CylinderExtractorOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(segment_jump_m, "cylinders.segment_jump_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(min_background_gap_m, "cylinders.min_background_gap_m"));
  RSP_RETURN_IF_ERROR(CheckPositive(bridge_jump_m, "cylinders.bridge_jump_m"));
  RSP_RETURN_IF_ERROR(
      CheckCount(bridge_gap_beams, 0, LaserOptions::kMaxBeams, "cylinders.bridge_gap_beams"));
  RSP_RETURN_IF_ERROR(CheckCount(min_points, 3, LaserOptions::kMaxBeams, "cylinders.min_points"));
  if (silhouette_min_points < 0 || silhouette_min_points >= min_points) {
    return Status::InvalidArgument(
        "cylinders.silhouette_min_points must be 0 (off) or between 1 and min_points - 1");
  }
  RSP_RETURN_IF_ERROR(CheckPositive(min_diameter_m, "cylinders.min_diameter_m"));
  RSP_RETURN_IF_ERROR(CheckLess(min_diameter_m, max_diameter_m, "cylinders.min_diameter_m",
                                "cylinders.max_diameter_m"));
  RSP_RETURN_IF_ERROR(CheckPositive(max_fit_rms_sigmas, "cylinders.max_fit_rms_sigmas"));
  RSP_RETURN_IF_ERROR(CheckCount(max_fit_iterations, 1, 1000, "cylinders.max_fit_iterations"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(range_sigma_floor_m, "cylinders.range_sigma_floor_m"));
  RSP_RETURN_IF_ERROR(
      CheckNonNegative(bearing_sigma_floor_rad, "cylinders.bearing_sigma_floor_rad"));
  return Status::Ok();
}

std::optional<CircleFit> FitCircle(const std::vector<Eigen::Vector2d>& points, double point_sigma,
                                   int max_iterations) {
  const int n = static_cast<int>(points.size());
  if (n < 3) return std::nullopt;
  // Start from the silhouette: the segment's angular half-width beta and nearest range r_near give
  // R = r_near sin(beta) / (1 - sin(beta)), centre on the middle bearing at r_near + R.
  const double bearing_first = std::atan2(points.front().y(), points.front().x());
  const double bearing_last = std::atan2(points.back().y(), points.back().x());
  const double half_width = 0.5 * std::abs(WrapAngle(bearing_last - bearing_first));
  double near_range = points.front().norm();
  for (const auto& p : points) near_range = std::min(near_range, p.norm());
  const double sin_beta = std::sin(std::min(half_width, 1.2));
  double radius = near_range * sin_beta / (1.0 - sin_beta);
  const double mid_bearing = bearing_first + 0.5 * WrapAngle(bearing_last - bearing_first);
  Eigen::Vector2d center =
      (near_range + radius) * Eigen::Vector2d(std::cos(mid_bearing), std::sin(mid_bearing));

  // Gauss-Newton on the orthogonal residuals e_k = |p_k - c| - R over (cx, cy, R).
  Eigen::Matrix3d JtJ;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    JtJ.setZero();
    Eigen::Vector3d Jte = Eigen::Vector3d::Zero();
    for (const auto& p : points) {
      const Eigen::Vector2d delta = p - center;
      const double distance = std::max(delta.norm(), 1e-9);
      const Eigen::Vector3d J(-delta.x() / distance, -delta.y() / distance, -1.0);
      JtJ += J * J.transpose();
      Jte += J * (distance - radius);
    }
    const Eigen::Vector3d step = JtJ.ldlt().solve(-Jte);
    if (!step.allFinite()) return std::nullopt;
    center += step.head<2>();
    radius += step.z();
    if (step.norm() < 1e-7) break;
  }
  if (!center.allFinite() || !(radius > 0.0)) return std::nullopt;

  double sum_squares = 0.0;
  for (const auto& p : points) sum_squares += std::pow((p - center).norm() - radius, 2);
  CircleFit fit;
  fit.center = center;
  fit.radius = radius;
  fit.rms_residual = std::sqrt(sum_squares / n);
  const Eigen::Matrix3d covariance = point_sigma * point_sigma * JtJ.inverse();
  fit.center_covariance = covariance.topLeftCorner<2, 2>();
  return fit;
}

CylinderExtractor::CylinderExtractor(const LaserOptions& laser,
                                     const CylinderExtractorOptions& options)
    : laser_(laser), options_(options) {}

Status CylinderExtractor::Extract(const LaserScan& scan, ObservationSet* observations) const {
  observations->time = scan.time;
  observations->observations.clear();
  RSP_RETURN_IF_ERROR(laser_.CheckScan(scan));
  const int n = static_cast<int>(scan.ranges.size());

  auto has_return = [&](int i) {
    return scan.ranges[i] >= laser_.min_range_m && scan.ranges[i] < laser_.max_range_m;
  };
  int i = 0;
  while (i < n) {
    if (!has_return(i)) {
      ++i;
      continue;
    }
    // A segment runs on while the range steps less than segment_jump_m from beam to beam. It
    // may cross up to bridge_gap_beams beams without a return, if the range across the gap
    // steps less than bridge_jump_m: a fence or hedge seen through gaps is one long segment,
    // not a row of posts.
    const int first = i;
    int last = i, count = 1;
    for (int k = i + 1; k < n && k - last <= options_.bridge_gap_beams + 1; ++k) {
      if (!has_return(k)) continue;
      const double step = std::abs(scan.ranges[k] - scan.ranges[last]);
      if (step >= (k == last + 1 ? options_.segment_jump_m : options_.bridge_jump_m)) break;
      last = k;
      ++count;
    }
    i = last + 1;
    const bool silhouette = count < options_.min_points;
    if (silhouette &&
        (options_.silhouette_min_points == 0 || count < options_.silhouette_min_points)) {
      continue;
    }
    if (options_.reject_occluded) {
      // The segment is incomplete, and its centre would be biased, when it touches the scan's
      // edge, when a nearer return just outside hides part of it, or when the surface goes on
      // past the usable range (a wall at grazing angle). A return just behind the edge (within
      // min_background_gap_m) says the segment is a part of a bush or hedge, not a trunk
      // standing clear.
      auto hidden_by = [&](int neighbour, int edge) {
        if (neighbour < 0 || neighbour >= n) return true;
        const double range = scan.ranges[neighbour];
        if (has_return(neighbour)) {
          return range < scan.ranges[edge] + options_.min_background_gap_m;
        }
        return range >= laser_.max_range_m &&
               std::abs(range - scan.ranges[edge]) < options_.segment_jump_m;
      };
      if (hidden_by(first - 1, first) || hidden_by(last + 1, last)) continue;
    }
    if (silhouette) {
      if (auto observation = Silhouette(scan, first, last)) {
        observations->observations.push_back(*observation);
      }
      continue;
    }
    std::vector<Eigen::Vector2d> points;
    points.reserve(last - first + 1);
    for (int k = first; k <= last; ++k) {
      if (!has_return(k)) continue;
      const double angle = scan.angle_min + k * scan.angle_increment;
      points.emplace_back(scan.ranges[k] * std::cos(angle), scan.ranges[k] * std::sin(angle));
    }
    // A chord longer than the largest cylinder cannot be one (walls, long boxes).
    if ((points.back() - points.front()).norm() > options_.max_diameter_m) continue;
    if (auto observation = FitSegment(points)) observations->observations.push_back(*observation);
  }
  return Status::Ok();
}

std::optional<RangeBearing> CylinderExtractor::Silhouette(const LaserScan& scan, int first,
                                                          int last) const {
  double nearest = scan.ranges[first], farthest = scan.ranges[first];
  for (int k = first; k <= last; ++k) {
    if (scan.ranges[k] < laser_.min_range_m || scan.ranges[k] >= laser_.max_range_m) continue;
    nearest = std::min(nearest, scan.ranges[k]);
    farthest = std::max(farthest, scan.ranges[k]);
  }
  const double width = (last - first + 1) * scan.angle_increment;  // The beams' angular cover.
  const double diameter = width * nearest;
  if (diameter < options_.min_diameter_m || diameter > options_.max_diameter_m) return std::nullopt;
  // The visible half of a trunk is at most a radius deep: deeper returns are two objects, or
  // one seen edge on.
  if (farthest - nearest > diameter / 2.0) return std::nullopt;
  RangeBearing observation;
  observation.range = nearest + diameter / 2.0;
  observation.bearing = scan.angle_min + 0.5 * (first + last) * scan.angle_increment;
  observation.diameter = diameter;
  // Half a beam of width either way on each side: the radius is uncertain by that much, the
  // bearing by half a beam.
  const double range_sigma =
      std::hypot(laser_.range_sigma_m, 0.5 * scan.angle_increment * nearest) +
      options_.range_sigma_floor_m;
  const double bearing_sigma = 0.5 * scan.angle_increment + options_.bearing_sigma_floor_rad;
  observation.covariance =
      Eigen::Vector2d(range_sigma * range_sigma, bearing_sigma * bearing_sigma).asDiagonal();
  return observation;
}

std::optional<RangeBearing> CylinderExtractor::FitSegment(
    const std::vector<Eigen::Vector2d>& points) const {
  const auto fit = FitCircle(points, laser_.range_sigma_m, options_.max_fit_iterations);
  if (!fit) return std::nullopt;
  const double diameter = 2.0 * fit->radius;
  if (diameter < options_.min_diameter_m || diameter > options_.max_diameter_m) return std::nullopt;
  if (fit->rms_residual > options_.max_fit_rms_sigmas * laser_.range_sigma_m) return std::nullopt;
  // The arc must bulge towards the sensor: its centre lies beyond the points (not a concave
  // corner or the inside of a curve).
  const double range = fit->center.norm();
  double mean_point_range = 0.0;
  for (const auto& p : points) mean_point_range += p.norm();
  mean_point_range /= static_cast<double>(points.size());
  if (range <= mean_point_range) return std::nullopt;
  // A cylinder shows nearly half its circumference, so the segment's chord is close to the
  // diameter; a short flat piece fitted by a small circle is not.
  const double chord = (points.back() - points.front()).norm();
  if (chord < 0.5 * diameter || chord > diameter + 4.0 * laser_.range_sigma_m) return std::nullopt;

  RangeBearing observation;
  observation.range = range;
  observation.bearing = std::atan2(fit->center.y(), fit->center.x());
  observation.diameter = diameter;
  Eigen::Matrix2d J_polar_center;
  J_polar_center << fit->center.x() / range, fit->center.y() / range,
      -fit->center.y() / (range * range), fit->center.x() / (range * range);
  observation.covariance = J_polar_center * fit->center_covariance * J_polar_center.transpose();
  observation.covariance(0, 0) += options_.range_sigma_floor_m * options_.range_sigma_floor_m;
  observation.covariance(1, 1) +=
      options_.bearing_sigma_floor_rad * options_.bearing_sigma_floor_rad;
  return observation;
}

}  // namespace rsp::core
