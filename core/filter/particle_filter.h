#ifndef RSP_CORE_FILTER_PARTICLE_FILTER_H_
#define RSP_CORE_FILTER_PARTICLE_FILTER_H_

#include <memory>
#include <utility>

#include "core/filter/catalog_filter.h"
#include "core/filter/particles.h"
#include "core/filter/random.h"
#include "core/motion/calibration.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// What MPF and FastSLAM 2.0 are built on and keep, beside the catalog's reads: the motion and
// sensor models, the process noise, the particle options, the calibration and the session's
// seeded generator (every draw comes from it: the same seed gives the same estimate).
class ParticleFilter : public CatalogFilter {
 protected:
  ParticleFilter(std::shared_ptr<const MotionModel> motion_model, const MotionNoiseOptions& noise,
                 const ObservationModel& sensor, const ParticleOptions& particles,
                 double grid_cell_m, const CalibrationSetup& calibration)
      : CatalogFilter(sensor, grid_cell_m),
        motion_model_(std::move(motion_model)),
        noise_(noise),
        sensor_(sensor.Clone()),
        options_(particles),
        calibration_(calibration),
        random_(particles.seed) {}

  std::shared_ptr<const MotionModel> motion_model_;
  MotionNoiseOptions noise_;
  std::shared_ptr<const ObservationModel> sensor_;  // Shared by copies: immutable.
  ParticleOptions options_;
  CalibrationSetup calibration_;
  Random random_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_PARTICLE_FILTER_H_
