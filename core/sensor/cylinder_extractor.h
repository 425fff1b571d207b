#ifndef RSP_CORE_SENSOR_CYLINDER_EXTRACTOR_H_
#define RSP_CORE_SENSOR_CYLINDER_EXTRACTOR_H_

#include <optional>

#include "core/sensor/feature_extractor.h"
#include "core/sensor/laser_options.h"

namespace rsp::core {

struct CylinderExtractorOptions {
  double segment_jump_m = 0.10;  // A range step larger than this between beams splits segments.
  // Beams without a return that a segment may cross, if the range across them steps less
  // than bridge_jump_m. 0: any missing return ends a segment.
  int bridge_gap_beams = 0;
  double bridge_jump_m = 0.5;
  int min_points = 4;  // Fewer beams on a segment cannot be told from noise.
  double min_diameter_m = 0.03;
  double max_diameter_m = 0.30;
  double max_fit_rms_sigmas = 2.0;  // Arc test: fit residual RMS <= this * laser range sigma.
  bool reject_occluded = true;      // Drop segments cut by a nearer object or the scan's edge.
  // With reject_occluded: also drop segments with a return less than this far behind an edge
  // (part of a bush or hedge, not a trunk standing clear). 0: off.
  double min_background_gap_m = 0.0;
  int max_fit_iterations = 15;
  double range_sigma_floor_m = 0.005;  // Added to the fit covariance: unmodelled error.
  double bearing_sigma_floor_rad = 0.002;
  // Far trunks hit by fewer than min_points beams: segments of at least this many beams are
  // taken from their silhouette instead of a circle fit (diameter = angular width x range,
  // centre one radius behind the nearest return). 0: off.
  int silhouette_min_points = 0;

  Status Validate() const;
};

// A circle fitted to one segment of a scan, in the sensor frame.
struct CircleFit {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0.0;
  double rms_residual = 0.0;
  Eigen::Matrix2d center_covariance = Eigen::Matrix2d::Zero();
};

// Geometric (orthogonal distance) circle fit by Gauss-Newton, started from the segment's
// silhouette. Returns nothing when the fit diverges. Points are in the sensor frame.
std::optional<CircleFit> FitCircle(const std::vector<Eigen::Vector2d>& points, double point_sigma,
                                   int max_iterations);

// Cylinder extraction from a raw scan: segment on range jumps, fit a circle to each segment,
// keep arcs of plausible diameter that bulge towards the sensor. Walls (huge radius), boxes and
// corners (poor arc fit) and concave shapes are rejected; the paper names them its main error.
class CylinderExtractor : public FeatureExtractor {
 public:
  // Both option structs must have passed Validate().
  CylinderExtractor(const LaserOptions& laser, const CylinderExtractorOptions& options);

  Status Extract(const LaserScan& scan, ObservationSet* observations) const override;

 private:
  std::optional<RangeBearing> FitSegment(const std::vector<Eigen::Vector2d>& points) const;
  std::optional<RangeBearing> Silhouette(const LaserScan& scan, int first, int last) const;

  LaserOptions laser_;
  CylinderExtractorOptions options_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_CYLINDER_EXTRACTOR_H_
