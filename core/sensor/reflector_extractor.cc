#include "core/sensor/reflector_extractor.h"

#include <cmath>

#include "core/common/validate.h"

namespace rsp::core {

Status ReflectorExtractorOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckFinite(min_intensity, "reflectors.min_intensity"));
  RSP_RETURN_IF_ERROR(CheckCount(min_points, 1, LaserOptions::kMaxBeams, "reflectors.min_points"));
  RSP_RETURN_IF_ERROR(CheckPositive(cluster_jump_m, "reflectors.cluster_jump_m"));
  RSP_RETURN_IF_ERROR(CheckPositive(max_width_m, "reflectors.max_width_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(reflector_radius_m, "reflectors.reflector_radius_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(range_sigma_floor_m, "reflectors.range_sigma_floor_m"));
  RSP_RETURN_IF_ERROR(
      CheckNonNegative(bearing_sigma_floor_rad, "reflectors.bearing_sigma_floor_rad"));
  return Status::Ok();
}

ReflectorExtractor::ReflectorExtractor(const LaserOptions& laser,
                                       const ReflectorExtractorOptions& options)
    : laser_(laser), options_(options) {}

Status ReflectorExtractor::Extract(const LaserScan& scan, ObservationSet* observations) const {
  observations->time = scan.time;
  observations->observations.clear();
  RSP_RETURN_IF_ERROR(laser_.CheckScan(scan));
  if (scan.intensities.empty()) {
    return Status::InvalidArgument(
        "scan has no intensities; the session's reflector extractor needs them");
  }
  const int n = static_cast<int>(scan.ranges.size());
  auto bright = [&](int i) {
    return scan.ranges[i] >= laser_.min_range_m && scan.ranges[i] < laser_.max_range_m &&
           scan.intensities[i] >= options_.min_intensity;
  };
  auto point = [&](int i) {
    const double angle = scan.angle_min + i * scan.angle_increment;
    return Eigen::Vector2d(scan.ranges[i] * std::cos(angle), scan.ranges[i] * std::sin(angle));
  };
  int i = 0;
  while (i < n) {
    if (!bright(i)) {
      ++i;
      continue;
    }
    const int first = i;
    int last = i;
    while (last + 1 < n && bright(last + 1) &&
           std::abs(scan.ranges[last + 1] - scan.ranges[last]) < options_.cluster_jump_m) {
      ++last;
    }
    i = last + 1;
    const int count = last - first + 1;
    if (count < options_.min_points) continue;
    if (options_.reject_cut) {
      auto cuts = [&](int neighbour, int edge) {
        if (neighbour < 0 || neighbour >= n) return true;
        const double range = scan.ranges[neighbour];
        if (range < laser_.min_range_m) return false;
        if (range < laser_.max_range_m) return range < scan.ranges[edge];      // A nearer return.
        return std::abs(range - scan.ranges[edge]) < options_.cluster_jump_m;  // Range limit.
      };
      if (cuts(first - 1, first) || cuts(last + 1, last)) continue;
    }
    const double width = (point(last) - point(first)).norm();
    if (width > options_.max_width_m) continue;
    double range_sum = 0.0;
    for (int k = first; k <= last; ++k) range_sum += scan.ranges[k];
    RangeBearing observation;
    observation.range = range_sum / count + options_.reflector_radius_m;
    observation.bearing = scan.angle_min + 0.5 * (first + last) * scan.angle_increment;
    observation.diameter = 2.0 * options_.reflector_radius_m;
    const double range_var = laser_.range_sigma_m * laser_.range_sigma_m / count +
                             options_.range_sigma_floor_m * options_.range_sigma_floor_m;
    const double bearing_var = scan.angle_increment * scan.angle_increment / (12.0 * count) +
                               options_.bearing_sigma_floor_rad * options_.bearing_sigma_floor_rad;
    observation.covariance = Eigen::Vector2d(range_var, bearing_var).asDiagonal();
    observations->observations.push_back(observation);
  }
  return Status::Ok();
}

}  // namespace rsp::core
