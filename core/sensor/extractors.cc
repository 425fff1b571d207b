#include "core/sensor/extractors.h"

namespace rsp::core {
namespace {

// Several extractors on one scan (cylinders and reflectors, say): all of them, in order.
class CompositeExtractor : public FeatureExtractor {
 public:
  explicit CompositeExtractor(std::vector<std::unique_ptr<FeatureExtractor>> parts)
      : parts_(std::move(parts)) {}

  Status Extract(const LaserScan& scan, ObservationSet* observations) const override {
    observations->time = scan.time;
    observations->observations.clear();
    ObservationSet part;
    for (const auto& extractor : parts_) {
      if (Status status = extractor->Extract(scan, &part); !status.ok()) {
        observations->observations.clear();
        return status;
      }
      observations->observations.insert(observations->observations.end(), part.observations.begin(),
                                        part.observations.end());
    }
    return Status::Ok();
  }

 private:
  std::vector<std::unique_ptr<FeatureExtractor>> parts_;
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
    const LaserOptions& laser, const std::vector<ExtractorOptions>& extractors) {
  if (extractors.size() == 1) return MakeOne(laser, extractors.front());
  std::vector<std::unique_ptr<FeatureExtractor>> parts;
  for (const auto& options : extractors) parts.push_back(MakeOne(laser, options));
  return std::make_unique<CompositeExtractor>(std::move(parts));
}

}  // namespace rsp::core
