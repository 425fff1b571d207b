#ifndef RSP_CORE_SENSOR_FEATURE_EXTRACTOR_H_
#define RSP_CORE_SENSOR_FEATURE_EXTRACTOR_H_

#include <vector>

#include "core/common/status.h"
#include "core/sensor/measurements.h"

namespace rsp::core {

// Sensor observation stage: turns one raw scan into landmark observations in the sensor frame.
// Implementations are stateless between scans, so one may be shared by a pipeline's callers.
class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;

  // Fills `observations` (time = scan.time). Rejects malformed scans (NaN ranges, a beam count
  // that does not match the configured laser) with INVALID_ARGUMENT and leaves the output empty.
  virtual Status Extract(const LaserScan& scan, ObservationSet* observations) const = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_FEATURE_EXTRACTOR_H_
