#include "core/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <tuple>

namespace rsp::core {

TrajectoryAccuracy EvaluateTrajectory(const std::vector<TrajectorySample>& samples) {
  TrajectoryAccuracy result;
  result.samples = static_cast<int>(samples.size());
  if (samples.empty()) return result;
  double sum = 0.0, sum_squares = 0.0, heading_sum = 0.0, dr_sum = 0.0;
  for (const auto& sample : samples) {
    const double error = (sample.estimate.translation() - sample.truth.translation()).norm();
    const double heading =
        std::abs(RadToDeg(WrapAngle(sample.estimate.theta - sample.truth.theta)));
    const double dr_error =
        (sample.dead_reckoning.translation() - sample.truth.translation()).norm();
    sum += error;
    sum_squares += error * error;
    heading_sum += heading;
    dr_sum += dr_error;
    result.max_abs_error_m = std::max(result.max_abs_error_m, error);
    result.max_heading_error_deg = std::max(result.max_heading_error_deg, heading);
    result.dead_reckoning_max_error_m = std::max(result.dead_reckoning_max_error_m, dr_error);
  }
  const double n = static_cast<double>(samples.size());
  result.mean_abs_error_m = sum / n;
  result.std_abs_error_m =
      std::sqrt(std::max(0.0, sum_squares / n - result.mean_abs_error_m * result.mean_abs_error_m));
  result.ate_rmse_m = std::sqrt(sum_squares / n);
  result.mean_heading_error_deg = heading_sum / n;
  result.dead_reckoning_mean_error_m = dr_sum / n;
  const auto& last = samples.back();
  result.final_error_m = (last.estimate.translation() - last.truth.translation()).norm();
  result.dead_reckoning_final_error_m =
      (last.dead_reckoning.translation() - last.truth.translation()).norm();
  return result;
}

MapAccuracy EvaluateMap(const std::vector<LandmarkEstimate>& mapped,
                        const std::vector<Eigen::Vector2d>& truth, double match_radius_m) {
  MapAccuracy result;
  result.true_landmarks = static_cast<int>(truth.size());
  std::vector<const LandmarkEstimate*> confirmed;
  for (const auto& landmark : mapped) {
    if (landmark.status == LandmarkStatus::kConfirmed) confirmed.push_back(&landmark);
  }
  result.landmarks_mapped = static_cast<int>(confirmed.size());

  std::vector<std::tuple<double, size_t, size_t>> pairs;  // (distance, mapped, true)
  for (size_t i = 0; i < confirmed.size(); ++i) {
    for (size_t j = 0; j < truth.size(); ++j) {
      const double distance = (confirmed[i]->position - truth[j]).norm();
      if (distance <= match_radius_m) pairs.emplace_back(distance, i, j);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<bool> mapped_used(confirmed.size(), false), truth_used(truth.size(), false);
  double sum = 0.0, sum_squares = 0.0;
  for (const auto& [distance, i, j] : pairs) {
    if (mapped_used[i] || truth_used[j]) continue;
    mapped_used[i] = truth_used[j] = true;
    ++result.landmarks_matched;
    sum += distance;
    sum_squares += distance * distance;
    result.max_error_m = std::max(result.max_error_m, distance);
  }
  for (size_t i = 0; i < confirmed.size(); ++i) {
    if (mapped_used[i]) continue;
    const bool near_truth = std::any_of(pairs.begin(), pairs.end(),
                                        [&](const auto& pair) { return std::get<1>(pair) == i; });
    ++(near_truth ? result.doubled_landmarks : result.false_landmarks);
  }
  result.missed_landmarks =
      static_cast<int>(std::count(truth_used.begin(), truth_used.end(), false));
  if (result.landmarks_matched > 0) {
    result.mean_error_m = sum / result.landmarks_matched;
    result.rmse_m = std::sqrt(sum_squares / result.landmarks_matched);
  }
  return result;
}

}  // namespace rsp::core
