#include "core/pipeline/pipeline_stages.h"

#include <algorithm>
#include <cassert>

#include "core/filter/compressed_ekf.h"
#include "core/filter/ekf_slam.h"
#include "core/filter/fastslam2.h"
#include "core/filter/localization_filter.h"
#include "core/filter/mpf_slam.h"
#include "core/observation/range_bearing_model.h"
#include "core/smoother/smoother_slam.h"

namespace rsp::core {

double GridCellSize(const LaserOptions& laser) { return std::max(laser.max_range_m / 2.0, 0.5); }

PipelineStages MakePipelineStages(const PipelineOptions& options, const PoseEstimate& initial,
                                  const StartingMap& map) {
  PipelineStages stages;
  const RangeBearingModel sensor(options.laser.robot_T_sensor);
  const double grid_cell_m = GridCellSize(options.laser);
  stages.extractor =
      MakeFeatureExtractor(options.laser, options.extractors, options.fuse_detections_within_m);
  stages.motion_model = MakeMotionModel(options.motion);
  stages.association = MakeDataAssociation(options.association);
  const CalibrationSetup calibration{options.calibration, TurnBiasPerSecond(options.motion.type)};
  CalibrationSetup particle_calibration = calibration;  // MPF and FastSLAM 2.0 may opt out.
  particle_calibration.options.odometry &= options.particles.calibrate_odometry;
  if (map.mode == MapMode::kLocalization) {
    stages.filter = std::make_unique<LocalizationFilter>(initial, stages.motion_model,
                                                         options.motion.noise, sensor, grid_cell_m);
    RelocalizationOptions relocalization = options.relocalization;
    if (relocalization.max_pair_distance_m == 0) {
      relocalization.max_pair_distance_m = 2 * options.laser.max_range_m;
    }
    stages.relocalizer = std::make_unique<Relocalizer>(relocalization, sensor, map.landmarks,
                                                       !map.pose_unknown, options.particles.seed);
    stages.map_fixed = true;
  } else {
    switch (options.algorithm) {
      case Algorithm::kEkf:
        if (options.ekf.compressed.enabled) {
          stages.filter = std::make_unique<CompressedEkf>(initial, stages.motion_model,
                                                          options.motion.noise, sensor, calibration,
                                                          options.ekf, options.laser.max_range_m);
        } else {
          stages.filter = std::make_unique<EkfSlam>(
              initial, stages.motion_model, options.motion.noise, sensor, calibration, options.ekf);
        }
        break;
      case Algorithm::kMpf:
        stages.filter =
            std::make_unique<MpfSlam>(initial, stages.motion_model, options.motion.noise, sensor,
                                      options.particles, grid_cell_m, particle_calibration);
        break;
      case Algorithm::kFastSlam2:
        stages.filter = std::make_unique<FastSlam2>(
            initial, stages.motion_model, options.motion.noise, sensor, options.particles,
            options.association.gate_chi2, grid_cell_m, particle_calibration);
        break;
      case Algorithm::kSmoother:
        stages.filter =
            std::make_unique<SmootherSlam>(initial, stages.motion_model, options.motion.noise,
                                           sensor, options.smoother, grid_cell_m, calibration);
        break;
    }
  }
  if (map.mode != MapMode::kMapping) {
    [[maybe_unused]] const Status seeded = stages.filter->SeedLandmarks(map.landmarks);
    assert(seeded.ok());  // Validated by SlamPipeline::Create.
  }
  if (map.mode != MapMode::kLocalization && options.revisits.enabled) {
    RevisitOptions revisits = options.revisits;
    if (revisits.search_radius_m == 0) revisits.search_radius_m = 2 * options.laser.max_range_m;
    stages.revisits =
        std::make_unique<RevisitRecognizer>(revisits, sensor, options.particles.seed + 1);
  }
  stages.maintenance = std::make_unique<MapMaintenance>(options.maintenance, options.laser, sensor);
  return stages;
}

}  // namespace rsp::core
