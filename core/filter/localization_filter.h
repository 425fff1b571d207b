#ifndef RSP_CORE_FILTER_LOCALIZATION_FILTER_H_
#define RSP_CORE_FILTER_LOCALIZATION_FILTER_H_

#include <memory>
#include <vector>

#include "core/filter/catalog_filter.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// Localization on a fixed map: an EKF over the robot pose alone, the landmarks held at their
// saved moments. A landmark's covariance enters each innovation (S = H_r P H_r^T +
// H_l C_l H_l^T + R) but it is never moved, so the map cannot drift; cost per scan is the
// landmarks in view (the catalog's grid), not the map's size. Sightings are not counted: the
// map stays as it was loaded. Landmarks added through AddLandmark are held fixed as well.
class LocalizationFilter : public CatalogFilter {
 public:
  LocalizationFilter(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                     const MotionNoiseOptions& noise, const ObservationModel& sensor,
                     double grid_cell_m);

  void Predict(const Increment& increment, double dt) override;
  Status Update(const std::vector<RangeBearing>& observations,
                const std::vector<Match>& matches) override;
  int64_t AddLandmark(const RangeBearing& observation) override;
  void RemoveLandmark(int64_t landmark_id) override { catalog_.Remove(landmark_id); }
  Status SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) override;
  Status ResetPose(const PoseEstimate& pose) override;

  int64_t skipped_updates() const override { return skipped_updates_; }
  size_t memory_bytes() const override;
  bool SaveState(StateWriter* out) const override;
  Status LoadState(StateReader* in) override;

 private:
  std::shared_ptr<const MotionModel> motion_model_;
  MotionNoiseOptions noise_;
  std::shared_ptr<const ObservationModel> sensor_;  // Shared by copies: immutable.
  int64_t skipped_updates_ = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_LOCALIZATION_FILTER_H_
