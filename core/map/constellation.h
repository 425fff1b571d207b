#ifndef RSP_CORE_MAP_CONSTELLATION_H_
#define RSP_CORE_MAP_CONSTELLATION_H_

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "core/common/landmark_grid.h"
#include "core/common/pose2.h"
#include "core/filter/random.h"

namespace rsp::core {

// Matching a constellation of points (observations placed in one frame by odometry) against
// landmark positions by their pairwise distances, trusting no prior pose: the geometric core
// of global relocalization (relocalizer.h) and of revisit recognition (revisit_recognizer.h).

struct ConstellationOptions {
  // A pair of points may be a pair of landmarks when their distances differ by at most this;
  // a point then lands on a landmark within inlier_gate_m.
  double pair_tolerance_m = 0.3;
  double inlier_gate_m = 0.5;
  int draws = 2000;  // RANSAC draws per match.
  // Two transforms are distinct (best and runner-up) when they differ by more than two gates in
  // translation or by this in rotation.
  double distinct_rotation_rad = 0.1;
};

// A candidate transform from the points' frame to the landmarks' frame, and its support.
struct ConstellationHypothesis {
  Pose2 map_T_points;
  int inliers = 0;    // Points on a landmark,
  int landmarks = 0;  // and the distinct landmarks they fall on.
};

struct ConstellationMatch {
  ConstellationHypothesis best;
  ConstellationHypothesis runner_up;  // The best of the poses distinct from `best`.
};

// Landmark positions with their pair index: every pair at most max_pair_distance_m apart,
// the max_pairs shortest, sorted by distance.
class ConstellationIndex {
 public:
  ConstellationIndex(std::vector<Eigen::Vector2d> landmarks, double inlier_gate_m,
                     double max_pair_distance_m, int max_pairs);

  const std::vector<Eigen::Vector2d>& landmarks() const { return landmarks_; }
  size_t pair_count() const { return pairs_.size(); }

  // RANSAC: each draw pairs two points with two landmarks at the same distance, which fixes a
  // transform; the one that puts points on the most distinct landmarks wins.
  ConstellationMatch Match(const std::vector<Eigen::Vector2d>& points,
                           const ConstellationOptions& options, Random* random) const;

  // The points `map_T_points` puts on a landmark within `gate` (point index, landmark index).
  ConstellationHypothesis Score(const std::vector<Eigen::Vector2d>& points,
                                const Pose2& map_T_points, double gate,
                                std::vector<std::pair<int, int>>* inliers) const;

  // How well `map_T_points` lays the points of `inliers` (point, landmark) on their landmarks:
  // the RMS residual, and the RMS spread of those landmarks about their centre (what fixes the
  // heading). What a found pose's covariance is made from.
  struct FitQuality {
    double rms_residual_m = 0.0;
    double rms_spread_m = 0.0;
  };
  FitQuality Quality(const std::vector<Eigen::Vector2d>& points,
                     const std::vector<std::pair<int, int>>& inliers,
                     const Pose2& map_T_points) const;

  // `hypothesis` refined by least squares over the points it puts on landmarks; kept as it is
  // when the fit would hold fewer landmarks.
  Pose2 Refine(const std::vector<Eigen::Vector2d>& points,
               const ConstellationHypothesis& hypothesis, double gate) const;

 private:
  struct Pair {
    double distance;
    int a, b;  // Indices into landmarks_.
  };

  std::vector<Eigen::Vector2d> landmarks_;
  LandmarkGrid grid_;  // Ids are indices into landmarks_.
  std::vector<Pair> pairs_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_MAP_CONSTELLATION_H_
