#ifndef RSP_CORE_SENSOR_REFLECTOR_EXTRACTOR_H_
#define RSP_CORE_SENSOR_REFLECTOR_EXTRACTOR_H_

#include "core/sensor/feature_extractor.h"
#include "core/sensor/laser_options.h"

namespace rsp::core {

struct ReflectorExtractorOptions {
  // A return at least this bright lies on a reflector. Player's laser reports 0 for plain
  // returns and 1 or more for retro-reflective ones; ACFR's SICK sets intensity bits.
  double min_intensity = 1.0;
  int min_points = 1;             // Fewer bright beams in a cluster: noise.
  double cluster_jump_m = 0.2;    // A range step larger than this between bright beams splits.
  double max_width_m = 0.5;       // A wider bright cluster is a reflective wall, not a beacon.
  double reflector_radius_m = 0;  // The beacon's radius: its centre lies this far behind.
  // Drop clusters that may be cut short: at the scan's edge, next to a nearer return (partly
  // hidden) or next to a beam past the usable range at about their range (cut by the range
  // limit). Their mean bearing and range would be biased.
  bool reject_cut = true;
  double range_sigma_floor_m = 0.01;  // Added to the cluster's covariance: unmodelled error.
  double bearing_sigma_floor_rad = 0.002;

  Status Validate() const;  // Field names in errors start with "reflectors.".
};

// Retro-reflective beacons (as on ACFR's vehicles and many AGVs): clusters of adjacent bright
// returns. Each cluster gives one observation at its mean range (plus the beacon radius) and
// mean bearing; range variance sigma^2 / n, bearing variance increment^2 / (12 n), plus floors.
// A scan without intensities is rejected: the session's config asks for them.
class ReflectorExtractor : public FeatureExtractor {
 public:
  // Both option structs must have passed Validate().
  ReflectorExtractor(const LaserOptions& laser, const ReflectorExtractorOptions& options);

  Status Extract(const LaserScan& scan, ObservationSet* observations) const override;

 private:
  LaserOptions laser_;
  ReflectorExtractorOptions options_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_REFLECTOR_EXTRACTOR_H_
