#include "core/eval/metrics.h"

#include <gtest/gtest.h>

namespace rsp::core {
namespace {

TEST(EvaluateTrajectoryTest, ComputesThePapersErrorStatistics) {
  // Position errors 0.1, 0.3 (and heading errors 0 and 10 degrees).
  const std::vector<TrajectorySample> samples = {
      {0.0, {0.1, 0, 0}, {0, 0, 0}, {1.0, 0, 0}},
      {1.0, {0, 0.3, DegToRad(10)}, {0, 0, 0}, {0, 2.0, 0}},
  };
  const TrajectoryAccuracy accuracy = EvaluateTrajectory(samples);
  EXPECT_NEAR(accuracy.mean_abs_error_m, 0.2, 1e-12);
  EXPECT_NEAR(accuracy.std_abs_error_m, 0.1, 1e-12);
  EXPECT_NEAR(accuracy.max_abs_error_m, 0.3, 1e-12);
  EXPECT_NEAR(accuracy.ate_rmse_m, std::sqrt(0.05), 1e-12);
  EXPECT_NEAR(accuracy.final_error_m, 0.3, 1e-12);
  EXPECT_NEAR(accuracy.max_heading_error_deg, 10.0, 1e-9);
  EXPECT_NEAR(accuracy.dead_reckoning_final_error_m, 2.0, 1e-12);
  EXPECT_NEAR(accuracy.dead_reckoning_max_error_m, 2.0, 1e-12);
}

TEST(EvaluateMapTest, CountsMatchedMissedFalseAndDoubledLandmarks) {
  auto mapped = [](int64_t id, double x, double y, LandmarkStatus status) {
    LandmarkEstimate l;
    l.id = id;
    l.position = {x, y};
    l.status = status;
    return l;
  };
  const std::vector<LandmarkEstimate> estimate = {
      mapped(1, 0.01, 0.0, LandmarkStatus::kConfirmed),  // Matches truth 0.
      mapped(2, 0.1, 0.0, LandmarkStatus::kConfirmed),   // Near truth 0, which is taken: doubled.
      mapped(3, 5.0, 5.0, LandmarkStatus::kConfirmed),   // Near nothing: false.
      mapped(4, 2.0, 0.0, LandmarkStatus::kTentative),   // Ignored.
  };
  const MapAccuracy accuracy =
      EvaluateMap(estimate, {{0.0, 0.0}, {2.0, 0.0}}, /*match_radius_m=*/0.3);
  EXPECT_EQ(accuracy.true_landmarks, 2);
  EXPECT_EQ(accuracy.landmarks_mapped, 3);
  EXPECT_EQ(accuracy.landmarks_matched, 1);
  EXPECT_EQ(accuracy.doubled_landmarks, 1);
  EXPECT_EQ(accuracy.false_landmarks, 1);
  EXPECT_EQ(accuracy.missed_landmarks, 1);
  EXPECT_NEAR(accuracy.max_error_m, 0.01, 1e-12);
}

}  // namespace
}  // namespace rsp::core
