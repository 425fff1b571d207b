#ifndef RSP_CLIENTS_DATASETS_DATASET_SCORING_H_
#define RSP_CLIENTS_DATASETS_DATASET_SCORING_H_

#include <functional>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "clients/datasets/dataset.h"
#include "core/common/rigid_fit.h"
#include "core/filter/slam_filter.h"

// Scoring a SLAM run against a dataset's ground truth: GPS (sparse, late, with glitches),
// Vicon poses, and landmark positions (in the truth's frame and after the best rigid fit).
namespace rsp::clients {

// Estimates further apart than this do not interpolate (they are 25 ms apart or closer in a
// running session; a larger gap is a stalled run).
constexpr double kMaxEstimateGapS = 0.5;

// The pose at time t, linear between the two samples around it (heading along the shorter
// arc); none outside the trajectory or where those samples are more than max_gap_s apart.
std::optional<core::Pose2> InterpolatePose(const Trajectory& trajectory, double t,
                                           double max_gap_s);

// GPS glitches, from the fixes alone: a fix is a glitch when reaching it from the last good fix
// would need more than max_speed_mps (plus slack_m for the receiver's own noise). The first fix
// is taken as good. The defaults are the stated rule: no car here goes 10 m/s (the Ute's
// fastest is 6.6 m/s), and 5 m covers the receiver's noise.
std::vector<bool> FlagGpsGlitches(const std::vector<TimedPosition>& gps,
                                  double max_speed_mps = 10.0, double slack_m = 5.0);

struct GpsScore {
  int fixes = 0;         // In the run's time span.
  int fixes_scored = 0;  // With an estimate around them.
  int glitches = 0;      // Of the scored ones, by FlagGpsGlitches.
  double rmse_m = 0.0;   // Over every scored fix.
  double rmse_without_glitches_m = 0.0;
  double mean_error_m = 0.0;  // Without glitches.
  double max_error_m = 0.0;   // Without glitches.
  // Without glitches, after the best rigid fit of the estimate onto GPS: what is left when the
  // unobservable whole-map rotation and shift are taken out (a diagnostic, not the score).
  double rmse_after_rigid_fit_m = 0.0;
  double rigid_fit_rotation_rad = 0.0;
  // Without glitches, the estimate rotated about the first scored fix so that its own first
  // kStartAlignmentPathM of GPS path fit best: the map's orientation taken from its start, not
  // from the initial heading it was given (a diagnostic; only when scoring starts within 5 m of
  // the first fix, else unset).
  std::optional<double> rmse_start_aligned_m;
  double start_alignment_rad = 0.0;
};

// The path length over which the start alignment is fitted: that of the initial heading's fit
// (VictoriaParkOptions::heading_fit_distance_m).
constexpr double kStartAlignmentPathM = 100.0;

// Compares the reference point (robot pose * robot_T_reference) with each fix, interpolating
// the estimate at the fix's time.
GpsScore ScoreAgainstGps(const Trajectory& estimate, const core::Pose2& robot_T_reference,
                         const std::vector<TimedPosition>& gps, const std::vector<bool>& glitch,
                         double max_gap_s);

struct TruthScore {
  int samples = 0;
  double ate_rmse_m = 0.0;  // Position RMSE in the truth's frame (no alignment).
  double mean_error_m = 0.0;
  double max_error_m = 0.0;
  double final_error_m = 0.0;
  double heading_rmse_deg = 0.0;
};

// Compares the estimate with every truth pose, at the truth's times.
TruthScore ScoreAgainstTruth(const Trajectory& estimate, const std::vector<TimedPose>& truth,
                             double max_gap_s);

using core::FitRigid2d;  // core/common/rigid_fit.h: the scores' rigid fits.

// A team's position RMSE per robot after one rigid fit of every robot's estimate together onto
// its truth (at the truth's times): what is left when the team's frame, which only its known
// starts fix, is taken out, and nothing per robot. estimates[r] pairs with truths[r].
std::vector<double> TeamAlignedAte(const std::vector<Trajectory>& estimates,
                                   const std::vector<std::vector<TimedPose>>& truths,
                                   double max_gap_s);

struct LandmarkScore {
  int true_landmarks = 0;
  int mapped = 0;              // Confirmed landmarks in the estimate.
  int scored = 0;              // Paired with a true landmark by identity.
  int doubled = 0;             // Further confirmed landmarks with an identity already scored.
  int unlabelled = 0;          // Confirmed landmarks whose identity is not in the truth.
  double rmse_m = 0.0;         // In the truth's frame.
  double rmse_fitted_m = 0.0;  // After the best rigid fit of the scored pairs.
  double max_fitted_error_m = 0.0;
  // After the best similarity fit (rigid and a scale): what is left when the map's scale,
  // unobservable when both the ranges and the odometry are off by a scale, is taken out too.
  double rmse_after_scale_fit_m = 0.0;
  double map_scale = 1.0;  // Of that fit: truth ~ map_scale x estimate.
  // Identity pairs whose truths were exchanged before scoring (see FindSwappedIdentities).
  std::vector<std::pair<int64_t, int64_t>> swapped_identities;
};

using IdentitySwaps = std::vector<std::pair<int64_t, int64_t>>;

// Calls visit(pose, sighting) for every sighting in the dataset's messages, with the true robot
// pose at its time (MRCLAM's Vicon); sightings where the truth has a gap are skipped.
void ForEachSightingAtTruePose(
    const Dataset& dataset,
    const std::function<void(const core::Pose2&, const rsp::v1::RangeBearing&)>& visit);

// Where the dataset's sightings put each identity: the median of every sighting placed with the
// true robot pose at its time (MRCLAM), by known_id. Independent of any estimate.
std::map<int64_t, Eigen::Vector2d> SightedLandmarkPositions(const Dataset& dataset);

// Identity pairs whose positions sit each at the other's true position: giving a and b each
// other's truths cuts their summed squared error at least fourfold (MRCLAM Dataset 1 has one
// such pair, see its SOURCE.md); the clearest first, each identity at most once.
IdentitySwaps FindSwappedIdentities(const std::map<int64_t, Eigen::Vector2d>& positions,
                                    const std::map<int64_t, Eigen::Vector2d>& truth);

// Scores confirmed landmarks by the identity they carry (known_id: the dataset's label of the
// sighting that created them), with the truths of each pair in `swaps` exchanged first (they
// are reported in the score). Of several landmarks with one identity, the one seen most is
// scored.
LandmarkScore ScoreLandmarks(const std::vector<core::LandmarkEstimate>& map,
                             const std::map<int64_t, Eigen::Vector2d>& truth,
                             const IdentitySwaps& swaps = {});

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_DATASETS_DATASET_SCORING_H_
