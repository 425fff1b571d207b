#ifndef RSP_CORE_PIPELINE_PIPELINE_STAGES_H_
#define RSP_CORE_PIPELINE_PIPELINE_STAGES_H_

#include <memory>

#include "core/association/data_association.h"
#include "core/filter/slam_filter.h"
#include "core/map/map_maintenance.h"
#include "core/map/relocalizer.h"
#include "core/map/revisit_recognizer.h"
#include "core/map/starting_map.h"
#include "core/motion/motion_model.h"
#include "core/pipeline/pipeline_options.h"
#include "core/sensor/feature_extractor.h"

namespace rsp::core {

// The stages of one pipeline; any may be replaced by the caller.
struct PipelineStages {
  std::unique_ptr<FeatureExtractor> extractor;
  std::shared_ptr<const MotionModel> motion_model;
  std::unique_ptr<DataAssociation> association;
  std::unique_ptr<SlamFilter> filter;
  std::unique_ptr<MapMaintenance> maintenance;
  bool map_fixed = false;  // Localization: maintenance never runs, the map stays as loaded.
  // Localization: finds the pose on the map when it is unknown, and checks every lock.
  std::unique_ptr<Relocalizer> relocalizer;
  // Mapping (revisits.enabled): recognises the revisits the association missed.
  std::unique_ptr<RevisitRecognizer> revisits;
};

// The landmark grid's cell for near-sensor queries: half the laser's range (~25 cells a query).
double GridCellSize(const LaserOptions& laser);

// Builds the default stages for `options` and `map` (both valid: see SlamPipeline::Create).
// Localization replaces the filter by a LocalizationFilter over the map (whatever the
// algorithm: the saved map is not re-estimated) and adds a Relocalizer; continuing seeds the
// algorithm's filter with the map.
PipelineStages MakePipelineStages(const PipelineOptions& options, const PoseEstimate& initial,
                                  const StartingMap& map = {});

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_PIPELINE_STAGES_H_
