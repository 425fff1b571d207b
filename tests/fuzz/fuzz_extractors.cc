// Cylinder and reflector extraction on arbitrary scans: the first byte picks the beam count's
// share of the input, the rest are float ranges (NaN and infinities included) and intensities.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "core/common/angle.h"
#include "core/sensor/extractors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp::core;
  if (size < 1 + 2 * sizeof(float)) return 0;
  const bool with_intensities = data[0] & 1;
  const size_t beams = (size - 1) / (with_intensities ? 2 * sizeof(float) : sizeof(float));
  if (beams < 2) return 0;
  LaserOptions laser;
  laser.beam_count = static_cast<int>(beams);
  laser.max_range_m = 8.0;
  laser.angular_resolution_rad = kPi / static_cast<double>(beams - 1);
  laser.field_of_view_rad = kPi;
  LaserScan scan;
  scan.angle_min = -kPi / 2.0;
  scan.angle_increment = laser.angular_resolution_rad;
  for (size_t k = 0; k < beams; ++k) {
    float value = 0.0f;
    std::memcpy(&value, data + 1 + k * sizeof(float), sizeof(float));
    scan.ranges.push_back(value);
    if (with_intensities) {
      std::memcpy(&value, data + 1 + (beams + k) * sizeof(float), sizeof(float));
      scan.intensities.push_back(value);
    }
  }
  static const std::vector<ExtractorOptions> extractors = {CylinderExtractorOptions{},
                                                           ReflectorExtractorOptions{}};
  if (!laser.Validate().ok()) return 0;
  for (const auto& options : extractors) {
    ObservationSet observations;
    MakeFeatureExtractor(laser, {options}, 0.0)->Extract(scan, &observations);
  }
  ObservationSet fused;  // Both at once, with detections of one object fused.
  MakeFeatureExtractor(laser, extractors, 0.3)->Extract(scan, &fused);
  return 0;
}
