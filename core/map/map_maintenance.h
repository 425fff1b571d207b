#ifndef RSP_CORE_MAP_MAP_MAINTENANCE_H_
#define RSP_CORE_MAP_MAP_MAINTENANCE_H_

#include <algorithm>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/association/data_association.h"
#include "core/filter/slam_filter.h"
#include "core/map/double_landmarks.h"
#include "core/observation/observation_model.h"
#include "core/sensor/laser_options.h"

namespace rsp::core {

struct MapMaintenanceOptions {
  int promote_after_sightings = 3;      // A tentative landmark joins the filter at this count.
  int drop_tentative_after_misses = 3;  // In-view scans without a sighting before it is dropped.
  double tentative_gate_m = 0.15;       // A new observation this close re-sights a tentative one.
  int drop_confirmed_after_misses =
      50;                         // Consecutive in-view misses of a mapped landmark; 0: never.
  double view_margin_m = 0.05;    // In view: inside the laser's range and field of view
  double view_margin_rad = 0.05;  // by these margins.
  // The map's size limit: at most this many landmarks in the filter, and as many tentative
  // ones. At the cap a promotion is refused (the candidate is dropped) and no new candidate
  // is started; both are counted in refused_at_cap. The map goes on being updated.
  static constexpr int kMaxLandmarks = 100000;
  int max_landmarks = 1000;
  DoubleLandmarkOptions doubles;  // Watching the map for landmarks mapped twice.
  // Merge the suspected doubles, where the filter can (SlamFilter::MergeLandmarks).
  bool merge_doubles = false;

  Status Validate() const;
};

struct MapMaintenanceCounts {
  int64_t promoted = 0;
  int64_t dropped_tentative = 0;
  int64_t dropped_confirmed = 0;
  int64_t refused_at_cap = 0;  // Candidates not started and promotions refused at max_landmarks.
  int64_t merged = 0;          // Suspected doubles merged (merge_doubles).
  double largest_merge_correction_m = 0.0;  // The pose's largest move by one merge.
  int64_t merges_refused = 0;  // Merges the filter's test refused (retried on twice the evidence).

  MapMaintenanceCounts& operator+=(const MapMaintenanceCounts& o) {
    promoted += o.promoted;
    dropped_tentative += o.dropped_tentative;
    dropped_confirmed += o.dropped_confirmed;
    refused_at_cap += o.refused_at_cap;
    merged += o.merged;
    largest_merge_correction_m = std::max(largest_merge_correction_m, o.largest_merge_correction_m);
    merges_refused += o.merges_refused;
    return *this;
  }
};

// Map maintenance (the paper's false and doubled features): observations that match nothing
// become tentative landmarks outside the filter, so a spurious reading never moves the robot
// estimate; a tentative landmark is promoted into the filter (initialised from its latest
// observation, with full cross-covariance) after enough sightings, and dropped when it goes
// unseen while in view. Mapped landmarks that stay unseen in view are removed as well.
class MapMaintenance {
 public:
  MapMaintenance(const MapMaintenanceOptions& options, const LaserOptions& laser,
                 const ObservationModel& sensor);

  // Runs after the update of one scan.
  void Maintain(const std::vector<RangeBearing>& observations, const Association& association,
                SlamFilter* filter);

  // Whether a measurement z = (range, bearing) lies inside the laser's view, by the margins.
  bool InView(const Eigen::Vector2d& z) const;

  // Tentative landmarks, with status kTentative and ids distinct from the filter's (negative).
  std::vector<LandmarkEstimate> tentative() const;
  const MapMaintenanceCounts& counts() const { return counts_; }
  // One landmark found to be another mapped again: merged into `keep` where the filter merges
  // (SlamFilter::MergeLandmarks) and `fuse` asks for it, removed otherwise; counted either way.
  // false: one of them is not mapped, or the filter refused.
  bool Merge(int64_t keep, int64_t drop, SlamFilter* filter, bool fuse = true);
  // What the map's sightings say of it (suspected doubles, landmarks in view and unseen).
  const MapHealth& health() const { return doubles_.health(); }
  // Why the newest refused merge was refused ("" before one).
  const std::string& last_merge_refusal() const { return last_merge_refusal_; }
  std::vector<std::pair<int64_t, int64_t>> SuspectedDoubles() const { return doubles_.Suspects(); }

  // Tentative landmarks, miss counts and counters, for a session's snapshot.
  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  struct Tentative {
    int64_t id;
    int64_t known_id;
    Eigen::Vector2d position;
    Eigen::Matrix2d covariance;
    int sightings;
    int misses;
  };

  // Counts (and drops) mapped landmarks in view and unseen; tells doubles_ what was in view.
  void CountConfirmedMisses(const Association& association, SlamFilter* filter);
  // Merges the suspected doubles the filter can merge, the younger id into the older.
  void MergeDoubles(SlamFilter* filter);
  void Merged(int64_t drop, double correction_m);  // The bookkeeping after a merge.
  Tentative* FindTentative(const RangeBearing& observation, const Eigen::Vector2d& position);

  MapMaintenanceOptions options_;
  LaserOptions laser_;
  std::shared_ptr<const ObservationModel> sensor_;  // Shared by copies: immutable.
  std::vector<Tentative> tentative_;
  std::unordered_map<int64_t, int> confirmed_misses_;
  int64_t next_tentative_id_ = -1;
  MapMaintenanceCounts counts_;
  DoubleLandmarks doubles_;
  std::string last_merge_refusal_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_MAP_MAINTENANCE_H_
