#include "core/sensor/extractors.h"

#include <cmath>

namespace rsp::core {
namespace {

// Squared distance between two detections' centres, in the sensor frame.
double SquaredDistance(const RangeBearing& a, const RangeBearing& b) {
  return a.range * a.range + b.range * b.range -
         2.0 * a.range * b.range * std::cos(a.bearing - b.bearing);
}

// Several extractors on one scan (cylinders and reflectors, say): all of them, in order, each
// object once.
class CompositeExtractor : public FeatureExtractor {
 public:
  CompositeExtractor(std::vector<std::unique_ptr<FeatureExtractor>> parts, double fuse_within_m)
      : parts_(std::move(parts)), fuse_within2_(fuse_within_m * fuse_within_m) {}

  Status Extract(const LaserScan& scan, ObservationSet* observations) const override {
    observations->time = scan.time;
    observations->observations.clear();
    observations->fused_detections = 0;
    ObservationSet part;
    for (const auto& extractor : parts_) {
      if (Status status = extractor->Extract(scan, &part); !status.ok()) {
        observations->observations.clear();
        observations->fused_detections = 0;
        return status;
      }
      const size_t earlier = observations->observations.size();
      for (const RangeBearing& detection : part.observations) {
        RangeBearing* same = Nearest(detection, observations->observations, earlier);
        if (!same) {
          observations->observations.push_back(detection);
          continue;
        }
        Fuse(detection, same);
        ++observations->fused_detections;
      }
    }
    return Status::Ok();
  }

 private:
  // The nearest of the first `earlier` detections within the fusion distance; null if none.
  RangeBearing* Nearest(const RangeBearing& detection, std::vector<RangeBearing>& kept,
                        size_t earlier) const {
    RangeBearing* nearest = nullptr;
    double best = fuse_within2_;
    for (size_t k = 0; k < earlier; ++k) {
      const double d2 = SquaredDistance(detection, kept[k]);
      if (d2 < best) {
        best = d2;
        nearest = &kept[k];
      }
    }
    return nearest;
  }

  // The earlier extractor's detection stands (config order is the priority: a cylinder fit
  // places the centre, a reflector's returns lie on the surface, ~0.8 radius nearer); the later
  // one gives only what it lacks.
  static void Fuse(const RangeBearing& later, RangeBearing* kept) {
    if (kept->diameter <= 0.0) kept->diameter = later.diameter;
    if (kept->known_id == kNoKnownId) kept->known_id = later.known_id;
  }

  std::vector<std::unique_ptr<FeatureExtractor>> parts_;
  double fuse_within2_;
};

std::unique_ptr<FeatureExtractor> MakeOne(const LaserOptions& laser,
                                          const ExtractorOptions& options) {
  if (const auto* cylinders = std::get_if<CylinderExtractorOptions>(&options)) {
    return std::make_unique<CylinderExtractor>(laser, *cylinders);
  }
  return std::make_unique<ReflectorExtractor>(laser, std::get<ReflectorExtractorOptions>(options));
}

}  // namespace

Status Validate(const ExtractorOptions& options) {
  return std::visit([](const auto& o) { return o.Validate(); }, options);
}

std::unique_ptr<FeatureExtractor> MakeFeatureExtractor(
    const LaserOptions& laser, const std::vector<ExtractorOptions>& extractors,
    double fuse_within_m) {
  if (extractors.size() == 1) return MakeOne(laser, extractors.front());
  std::vector<std::unique_ptr<FeatureExtractor>> parts;
  for (const auto& options : extractors) parts.push_back(MakeOne(laser, options));
  return std::make_unique<CompositeExtractor>(std::move(parts), fuse_within_m);
}

}  // namespace rsp::core
