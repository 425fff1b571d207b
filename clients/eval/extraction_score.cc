#include "clients/eval/extraction_score.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include "core/sensor/extractors.h"
#include "proto/config_options.h"
#include "proto/conversion.h"

namespace rsp::clients {
namespace {

Eigen::Vector2d Point(const core::RangeBearing& z) {
  return {z.range * std::cos(z.bearing), z.range * std::sin(z.bearing)};
}

}  // namespace

ExtractionScore ScoreExtraction(const std::vector<core::ObservationSet>& ours,
                                const std::vector<core::ObservationSet>& reference,
                                double match_radius_m, double max_range_m) {
  ExtractionScore score;
  double offsets = 0.0;
  for (size_t scan = 0; scan < std::min(ours.size(), reference.size()); ++scan) {
    const auto& a = ours[scan].observations;
    std::vector<core::RangeBearing> b;
    for (const auto& z : reference[scan].observations) {
      if (z.range <= max_range_m) b.push_back(z);
    }
    score.detections += static_cast<int>(a.size());
    score.reference += static_cast<int>(b.size());
    std::vector<std::tuple<double, size_t, size_t>> pairs;
    for (size_t i = 0; i < a.size(); ++i) {
      for (size_t j = 0; j < b.size(); ++j) {
        const double d = (Point(a[i]) - Point(b[j])).norm();
        if (d <= match_radius_m) pairs.emplace_back(d, i, j);
      }
    }
    std::sort(pairs.begin(), pairs.end());
    std::vector<bool> used_a(a.size()), used_b(b.size());
    for (const auto& [d, i, j] : pairs) {
      if (used_a[i] || used_b[j]) continue;
      used_a[i] = used_b[j] = true;
      ++score.matched;
      offsets += d;
    }
    score.matched_ours.push_back(std::move(used_a));
  }
  if (score.reference > 0) score.recall = static_cast<double>(score.matched) / score.reference;
  if (score.detections > 0) {
    score.precision = static_cast<double>(score.matched) / score.detections;
  }
  if (score.matched > 0) score.mean_offset_m = offsets / score.matched;
  return score;
}

core::Status ScoreOwnExtraction(const Dataset& dataset, const core::PipelineOptions& options,
                                std::vector<core::ObservationSet>* detections,
                                ExtractionScore* score) {
  const auto extractor = core::MakeFeatureExtractor(options.laser, options.extractors,
                                                    options.fuse_detections_within_m);
  std::vector<core::ObservationSet>& ours = *detections;
  ours.clear();
  for (const auto& message : dataset.messages) {
    if (!message.has_scan()) continue;
    core::ObservationSet set;
    RSP_RETURN_IF_ERROR(extractor->Extract(proto::FromProto(message.scan(), message.time()), &set));
    ours.push_back(std::move(set));
  }
  constexpr double kMatchRadiusM = 0.5;
  *score =
      ScoreExtraction(ours, dataset.reference_detections, kMatchRadiusM, options.laser.max_range_m);
  return core::Status::Ok();
}

}  // namespace rsp::clients
