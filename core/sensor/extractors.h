#ifndef RSP_CORE_SENSOR_EXTRACTORS_H_
#define RSP_CORE_SENSOR_EXTRACTORS_H_

#include <memory>
#include <variant>
#include <vector>

#include "core/sensor/cylinder_extractor.h"
#include "core/sensor/feature_extractor.h"
#include "core/sensor/reflector_extractor.h"

namespace rsp::core {

// One feature extractor of a session, chosen by its options' type. A new extractor is a new
// alternative here, a case in MakeFeatureExtractor, and its options' proto message.
using ExtractorOptions = std::variant<CylinderExtractorOptions, ReflectorExtractorOptions>;

Status Validate(const ExtractorOptions& options);

// The session's extractor: the one configured, or all of them run on every scan with their
// observations joined in config order. A detection closer than `fuse_within_m` (sensor frame)
// to one of an earlier extractor's is the same object seen twice (a post that is a cylinder
// and a reflector): the earlier one is kept, config order being the priority (both come from
// the same beams, so their errors are not independent and are not combined; a cylinder fit
// places the centre where a reflector's returns lie on the surface), with the later's
// diameter and identity where it has none; counted in fused_detections. 0: no fusion.
// `extractors` is non-empty and valid.
std::unique_ptr<FeatureExtractor> MakeFeatureExtractor(
    const LaserOptions& laser, const std::vector<ExtractorOptions>& extractors,
    double fuse_within_m);

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_EXTRACTORS_H_
