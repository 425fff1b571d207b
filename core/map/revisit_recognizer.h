#ifndef RSP_CORE_MAP_REVISIT_RECOGNIZER_H_
#define RSP_CORE_MAP_REVISIT_RECOGNIZER_H_

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/association/data_association.h"
#include "core/common/pose2.h"
#include "core/common/state_io.h"
#include "core/common/status.h"
#include "core/filter/random.h"
#include "core/filter/slam_filter.h"
#include "core/map/constellation.h"
#include "core/motion/motion_model.h"
#include "core/observation/observation_model.h"

namespace rsp::core {

struct RevisitOptions {
  bool enabled = false;
  // The constellation: the observations of the last window_scans scans, placed by odometry.
  int window_scans = 50;
  // Landmarks first matched less than recent_s ago are the suspects (a missed revisit maps
  // its landmarks anew): they are never match candidates, the older landmarks are.
  double recent_s = 20.0;
  // A search runs when the window holds at least this many observations the old landmarks do
  // not explain (unmatched, or matched to recent landmarks).
  int min_unexplained = 4;
  double pair_tolerance_m = 0.3;
  double inlier_gate_m = 0.3;
  int draws = 300;  // RANSAC draws per search.
  // Accept a match only when it puts observations on at least min_support distinct old
  // landmarks and min_support_share of the window's distinct points on them, min_gain
  // landmarks more than the estimate does, ambiguity_margin more than any other pose does, the
  // chance of that many landmarks by coincidence (the window's distinct points falling at
  // random on the candidates' density, over every draw) is at most
  // max_false_match_probability, and the robot moves at most max_correction_m and turns at
  // most max_correction_rad (more than odometry drifts between two sightings of the map).
  int min_support = 4;
  double min_support_share = 0.5;  // Of the window's distinct points, on old landmarks.
  int min_gain = 2;
  int ambiguity_margin = 2;
  double max_false_match_probability = 1e-3;
  double max_correction_m = 5.0;
  double max_correction_rad = 0.8;
  // Candidates: the old landmarks within search_radius_m of the robot (0: twice the laser's
  // range, set by the pipeline), at most max_candidates, the nearest.
  double search_radius_m = 0.0;
  int max_candidates = 200;

  Status Validate() const;
};

// A recognised revisit: the correction it applies, the current scan's observations on old
// landmarks, and the recent landmarks that are old ones mapped again.
struct Revisit {
  PoseEstimate pose;            // The robot where the old landmarks put it, with the fit's spread.
  double correction_m = 0.0;    // How far it moves the robot,
  double correction_rad = 0.0;  // and turns it.
  std::vector<Match> matches;   // Into the current scan's observations.
  std::vector<std::pair<int64_t, int64_t>> doubles;  // (old landmark kept, recent one dropped).
  std::string description;                           // In words, for the log.
};

struct RevisitCounts {
  int64_t searches = 0;
  int64_t recognised = 0;
  int64_t refused_ambiguous = 0;  // The best match was not unambiguous or not unlikely enough.
  double largest_correction_m = 0.0;
};

// Recognises a revisit the association missed, without trusting the pose covariance: after a
// long blind stretch the pose is off by more than its covariance admits, the gate sends the
// old landmarks' sightings to new ones, and the map grows doubles. The window's observations
// are matched as a constellation (constellation.h) against the old landmarks near the robot;
// an accepted match says where the robot is, which observations are which old landmarks, and
// which recent landmarks are doubles. Not thread-safe: one owner (the pipeline).
class RevisitRecognizer {
 public:
  RevisitRecognizer(const RevisitOptions& options, const ObservationModel& sensor, uint64_t seed);

  // The robot moved by odometry: the window's frame follows odometry alone, never a
  // correction.
  void Move(const MotionModel& motion, const Increment& increment) {
    odometry_pose_ = motion.Apply(odometry_pose_, increment).pose;
  }

  // One scan's observations and the association's verdict on them, before the update. A
  // revisit when the window, matched against the old landmarks of `filter`, proves one.
  std::optional<Revisit> Observe(double time, const std::vector<RangeBearing>& observations,
                                 const Association& association, const SlamFilter& filter);

  const RevisitCounts& counts() const { return counts_; }

  void SaveState(StateWriter* out) const;
  bool LoadState(StateReader* in);

 private:
  struct WindowScan {
    double time = 0.0;
    std::vector<Eigen::Vector2d> points;  // In the odometry frame.
    int unexplained = 0;
  };

  bool Recent(int64_t landmark_id, double time);
  // Matches the window's distinct objects against the old landmarks near the robot.
  std::optional<Revisit> Search(double time, const SlamFilter& filter);

  RevisitOptions options_;
  std::shared_ptr<const ObservationModel> sensor_;
  Random random_;
  Pose2 odometry_pose_;
  std::deque<WindowScan> window_;
  int unexplained_ = 0;                                // Summed over the window.
  std::unordered_map<int64_t, double> first_matched_;  // Landmark id -> time.
  RevisitCounts counts_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_REVISIT_RECOGNIZER_H_
