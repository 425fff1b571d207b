#ifndef RSP_CORE_FILTER_CATALOG_FILTER_H_
#define RSP_CORE_FILTER_CATALOG_FILTER_H_

#include <optional>
#include <vector>

#include "core/filter/landmark_catalog.h"
#include "core/filter/particles.h"
#include "core/filter/slam_filter.h"

namespace rsp::core {

// What the particle filters (MPF, FastSLAM 2.0) share: their pose particles' moments and a
// LandmarkCatalog of their landmarks' moments answer every read and every association query,
// so those are written once here. A subclass keeps pose_ and the catalog's moments current.
class CatalogFilter : public SlamFilter {
 public:
  std::vector<int64_t> LandmarksNearSensor(double radius) const override {
    return catalog_.Near(pose_.mean, radius);
  }
  std::optional<int64_t> FindByKnownId(int64_t known_id) const override {
    return catalog_.FindByKnownId(known_id);
  }
  LandmarkPrediction PredictObservation(int64_t landmark_id) const override {
    return catalog_.Predict(pose_, landmark_id);
  }

  PoseEstimate pose() const override { return {pose_.mean, pose_.covariance}; }
  std::vector<LandmarkEstimate> landmarks() const override { return catalog_.Estimates(); }
  std::optional<LandmarkEstimate> landmark(int64_t landmark_id) const override {
    return catalog_.Estimate(landmark_id);
  }
  LandmarkChanges TakeLandmarkChanges() override { return catalog_.TakeChanges(); }
  int landmark_count() const override { return catalog_.size(); }

 protected:
  // What the two subclasses' snapshots share: the pose moments and the catalog.
  void SaveCatalog(StateWriter* out) const {
    out->Put(pose_.mean);
    out->PutMatrix(pose_.covariance);
    catalog_.SaveState(out);
  }
  bool LoadCatalog(StateReader* in) {
    return in->Get(&pose_.mean) && in->GetMatrix(&pose_.covariance) && catalog_.LoadState(in);
  }

 protected:
  CatalogFilter(const ObservationModel& sensor, double grid_cell_m)
      : catalog_(sensor, grid_cell_m) {}

  PoseMoments pose_;  // Moments of the pose particles, refreshed after every step.
  LandmarkCatalog catalog_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_CATALOG_FILTER_H_
