#ifndef RSP_CORE_FILTER_LANDMARK_CATALOG_H_
#define RSP_CORE_FILTER_LANDMARK_CATALOG_H_

#include <cstdint>
#include <optional>
#include <unordered_map>
#include <vector>

#include "core/association/data_association.h"
#include "core/common/landmark_grid.h"
#include "core/filter/particles.h"
#include "core/filter/slam_filter.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

// The particle filters' summary of their map: each landmark's Gaussian moments (mean and
// covariance of its particles or of its per-particle EKFs), its identity and sightings, in a
// grid for near-sensor queries. It answers the association's questions (LandmarkMapView) from
// those moments, so association and map maintenance stay shared with EKF. Cost per query is
// what is near the sensor, never the map size.
class LandmarkCatalog {
 public:
  LandmarkCatalog(const ObservationModel& sensor, double grid_cell_m);

  int64_t Add(int64_t known_id, const PointMoments& moments);  // Returns the new id (never reused).
  // Adds a saved map's landmark under its own id (absent so far); later ids come after it.
  void Insert(const LandmarkEstimate& landmark, const PointMoments& moments);
  void SetMoments(int64_t id, const PointMoments& moments);
  void CountSighting(int64_t id);
  void Remove(int64_t id);

  bool Contains(int64_t id) const { return entries_.count(id) != 0; }
  int size() const { return static_cast<int>(entries_.size()); }

  // LandmarkMapView over the current pose moments; the robot-landmark cross-covariance is zero
  // in a factored (particle) filter.
  std::vector<int64_t> Near(const Pose2& world_T_robot, double radius) const;
  std::optional<int64_t> FindByKnownId(int64_t known_id) const;
  LandmarkPrediction Predict(const PoseMoments& pose, int64_t id) const;

  std::vector<LandmarkEstimate> Estimates() const;  // In id order: O(N log N), for full reads.
  std::optional<LandmarkEstimate> Estimate(int64_t id) const;

  // Landmarks added, moved, re-sighted or removed since the last call (SlamFilter's contract).
  LandmarkChanges TakeChanges();

  // Every entry and the bookkeeping, for a filter's snapshot; the grid is rebuilt on load.
  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  struct Entry {
    int64_t known_id;
    int sightings;
    PointMoments moments;
  };

  std::shared_ptr<const ObservationModel> sensor_;  // Shared by copies: immutable.
  std::unordered_map<int64_t, Entry> entries_;
  std::unordered_map<int64_t, int64_t> id_of_known_id_;
  LandmarkGrid grid_;
  int64_t next_id_ = 1;
  LandmarkChanges changes_;  // `changed` may repeat an id until TakeChanges.
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_LANDMARK_CATALOG_H_
