#ifndef RSP_CORE_MAP_DOUBLE_LANDMARKS_H_
#define RSP_CORE_MAP_DOUBLE_LANDMARKS_H_

#include <cstdint>
#include <deque>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/sensor/measurements.h"

// Landmarks mapped twice, found by negative information rather than by the marginals: a double
// sits 0.85-1.6 m from its twin at Mahalanobis^2 12-410 (a revisit predicted from a pose that
// was too sure of itself), so no gate on the estimate tells it from a true neighbour. What does
// is that the two are one object: they are never seen in the same scan, and each is seen where
// the other was predicted in view and missed. Two true neighbours are seen together.
namespace rsp::core {

struct DoubleLandmarkOptions {
  double within_m = 2.0;        // Pairs closer than this are watched.
  int exclusive_sightings = 3;  // Scans each was seen, the other predicted in view and missed.
  // A twin that replaced the other: the younger seen this many scans with the older predicted
  // in view and missed, the older never seen since the younger was mapped. 0: not watched.
  int replaced_sightings = 10;
  int window_scans = 100;  // The unseen share is over this many scans.
  // Closer than this, two landmarks are one object: no two posts the extractors separate sit
  // that close (the cylinder extractor's max_diameter_m: two such posts would overlap).
  double min_separation_m = 0.3;

  Status Validate() const;
};

// What the map's own sightings say about it (the consistency monitor judges it).
struct MapHealth {
  int suspected_doubles = 0;  // Pairs that look like one landmark mapped twice.
  int64_t watched_pairs = 0;
  // Of the landmarks predicted in view over the window, the share not seen.
  double unseen_share = 0.0;
  int64_t predicted_in_view = 0;  // Over the window.
  int crowded_pairs = 0;          // Pairs last seen in view closer than min_separation_m.
  double min_separation_m = 0.0;
};

class DoubleLandmarks {
 public:
  // A landmark in view this scan: its predicted (range, bearing) from the sensor, and whether
  // a sighting matched it.
  struct InView {
    int64_t id = 0;
    Eigen::Vector2d z = Eigen::Vector2d::Zero();
    bool seen = false;
    int64_t known_id = kNoKnownId;  // Two different identities are never one landmark.
  };

  explicit DoubleLandmarks(const DoubleLandmarkOptions& options) : options_(options) {}

  // One scan's landmarks predicted in view (from the estimate after its update).
  void Observe(const std::vector<InView>& in_view);
  void Forget(int64_t id);  // A landmark removed from the map.

  const MapHealth& health() const { return health_; }
  std::vector<std::pair<int64_t, int64_t>> Suspects() const;  // Lower id first.
  // The suspects worth a merge: not refused, or with twice the evidence they had when refused.
  std::vector<std::pair<int64_t, int64_t>> MergeCandidates() const;
  void RefuseMerge(const std::pair<int64_t, int64_t>& pair);  // A merge of it failed its test.

  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  struct Evidence {
    int32_t together = 0;     // Scans where both were seen.
    int32_t first_only = 0;   // Scans the lower id was seen, the other in view and missed.
    int32_t second_only = 0;  // The same the other way round.
    int32_t refused_at = 0;   // first_only + second_only when a merge of it was refused.
  };
  bool Suspect(const Evidence& evidence) const;
  void Summarize();  // health_ from pairs_ and window_.

  DoubleLandmarkOptions options_;
  std::map<std::pair<int64_t, int64_t>, Evidence> pairs_;
  std::set<std::pair<int64_t, int64_t>> crowded_;
  std::deque<std::pair<int32_t, int32_t>> window_;  // Per scan: (predicted in view, unseen).
  MapHealth health_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_DOUBLE_LANDMARKS_H_
