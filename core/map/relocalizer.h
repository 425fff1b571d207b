#ifndef RSP_CORE_MAP_RELOCALIZER_H_
#define RSP_CORE_MAP_RELOCALIZER_H_

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/common/pose2.h"
#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/filter/random.h"
#include "core/filter/slam_filter.h"
#include "core/map/constellation.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

struct RelocalizationOptions {
  // Searching: the observations of the last this many scans, placed by odometry, are matched
  // against the map together (one scan of a sparse map sees too few landmarks).
  int window_scans = 10;
  // A pair of observations may be a pair of landmarks when their distances differ by at most
  // this; an observation then lands on a landmark within inlier_gate_m.
  double pair_tolerance_m = 0.3;
  double inlier_gate_m = 0.5;
  // Lock on when the best pose puts observations on at least min_inliers distinct landmarks,
  // min_inlier_share of the window's observations on landmarks, and beats any other pose by
  // ambiguity_margin distinct landmarks.
  int min_inliers = 5;
  double min_inlier_share = 0.5;
  int ambiguity_margin = 2;
  int hypotheses_per_scan = 2000;  // RANSAC draws per scan while searching.
  // Locked: over the last check_window_scans scans, of at least min_check_observations map
  // landmarks expected in view, fewer than min_match_share matched means a wrong lock:
  // reported, and the search starts again. (Outdoors many mapped trees in view are hidden
  // behind others: Victoria Park's first half sees about a fifth of them from the right pose.)
  // Where the estimate expects no map landmark in view but min_check_observations
  // observations matched nothing, the robot is off the map, or back on it with a pose that
  // drifted on odometry: a search runs (the pose is kept until it locks).
  int check_window_scans = 30;
  int min_check_observations = 15;
  double min_match_share = 0.08;
  // Landmark pairs farther apart than this are not indexed (default: twice the laser's range,
  // set by the pipeline); at most max_pairs pairs are kept, the shortest.
  double max_pair_distance_m = 0.0;
  int max_pairs = 2000000;

  Status Validate() const;
};

enum class LocalizationState { kSearching, kLocked };

struct RelocalizationStatus {
  LocalizationState state = LocalizationState::kSearching;
  int64_t locks = 0;
  int64_t lost_locks = 0;        // Locks found wrong by the check.
  int64_t off_map_searches = 0;  // Searches started off the map (see RelocalizationOptions).
  int64_t searched_scans = 0;
  std::optional<double> first_lock_time;
  std::optional<double> last_lock_time;
  int64_t scans_until_first_lock = 0;
  std::string last_event;  // What happened last, in words.
};

// Finds the robot on a fixed map without an initial pose (global relocalization), and checks a
// lock as the robot goes on. Searching: the window's observations matched as a constellation
// against the map (constellation.h: RANSAC over pairwise distances), refined by least squares.
// Cost per search step: hypotheses_per_scan draws, each checked against the window through a
// grid.
class Relocalizer {
 public:
  // `map` are the fixed landmarks; `pose_known`: the session's initial pose is trusted (start
  // locked). `seed` drives the RANSAC draws.
  Relocalizer(const RelocalizationOptions& options, const ObservationModel& sensor,
              const std::vector<LandmarkEstimate>& map, bool pose_known, uint64_t seed);

  bool locked() const { return status_.state == LocalizationState::kLocked; }
  const RelocalizationStatus& status() const { return status_; }

  // Searching: adds one scan's observations, seen from `odometry_pose` (the filter's dead-
  // reckoned pose), and tries to lock on. Returns the map pose (and its covariance) that
  // corresponds to odometry_pose on lock-on.
  std::optional<PoseEstimate> Search(double time, const std::vector<RangeBearing>& observations,
                                     const Pose2& odometry_pose);

  // Locked: one scan's observations, map landmarks expected in view and matched observations.
  // false: the lock is found wrong, or the robot off the map (status says which), and the
  // search starts again.
  bool Check(double time, int observations, int expected, int matched);

  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  RelocalizationOptions options_;
  std::shared_ptr<const ObservationModel> sensor_;
  ConstellationIndex index_;  // The map's positions, index = order of the saved map.
  Random random_;
  // The search window: observation points in the odometry frame, and each scan's count.
  std::vector<Eigen::Vector2d> window_points_;
  std::deque<int> window_counts_;
  // The check: per scan, and the sums over the window.
  struct CheckCounts {
    int observations = 0, expected = 0, matched = 0;
  };
  std::deque<CheckCounts> checks_;
  CheckCounts check_sums_;
  RelocalizationStatus status_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_RELOCALIZER_H_
