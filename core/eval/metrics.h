#ifndef RSP_CORE_EVAL_METRICS_H_
#define RSP_CORE_EVAL_METRICS_H_

#include <vector>

#include "core/common/pose2.h"
#include "core/filter/slam_filter.h"

namespace rsp::core {

// One comparison instant: the SLAM estimate, the ground truth and dead reckoning at one time.
struct TrajectorySample {
  double time = 0.0;
  Pose2 estimate;
  Pose2 truth;
  Pose2 dead_reckoning;
};

struct TrajectoryAccuracy {
  int samples = 0;
  double mean_abs_error_m = 0.0;  // The paper's mean / standard deviation / maximum of the
  double std_abs_error_m = 0.0;   // absolute position error |p_est - p_true|.
  double max_abs_error_m = 0.0;
  double ate_rmse_m = 0.0;  // RMS of the same errors (same frame, no alignment).
  double final_error_m = 0.0;
  double mean_heading_error_deg = 0.0;
  double max_heading_error_deg = 0.0;
  double dead_reckoning_mean_error_m = 0.0;
  double dead_reckoning_max_error_m = 0.0;
  double dead_reckoning_final_error_m = 0.0;
};

struct MapAccuracy {
  int true_landmarks = 0;
  int landmarks_mapped = 0;   // Confirmed landmarks in the estimate.
  int landmarks_matched = 0;  // Mapped landmarks paired one to one with a true landmark.
  int missed_landmarks = 0;   // True landmarks with no mapped landmark within the radius.
  int false_landmarks = 0;    // Mapped landmarks with no true landmark within the radius.
  int doubled_landmarks = 0;  // Mapped landmarks near a true landmark that another one took.
  double mean_error_m = 0.0;
  double max_error_m = 0.0;
  double rmse_m = 0.0;
};

TrajectoryAccuracy EvaluateTrajectory(const std::vector<TrajectorySample>& samples);

// Pairs mapped and true landmarks greedily by distance (closest pairs first, one to one,
// within match_radius_m) and scores the pairs. Tentative landmarks are ignored.
MapAccuracy EvaluateMap(const std::vector<LandmarkEstimate>& mapped,
                        const std::vector<Eigen::Vector2d>& truth, double match_radius_m);

}  // namespace rsp::core

#endif  // RSP_CORE_EVAL_METRICS_H_
