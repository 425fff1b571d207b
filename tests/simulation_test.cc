// Accuracy regression tests: the paper's experiments in simulation, through the whole pipeline.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "core/eval/experiment.h"

namespace rsp::testing {

using core::Algorithm;
using core::AlgorithmName;
using core::DefaultPipelineOptions;
using core::ExperimentResult;
using core::PipelineOptions;
using core::RunSimulatedExperiment;
using core::Status;
namespace {

ExperimentResult RunScenario(const core::Scenario& scenario, uint64_t seed,
                             Algorithm algorithm = Algorithm::kEkf) {
  ExperimentResult result;
  PipelineOptions options = DefaultPipelineOptions(scenario);
  options.algorithm = algorithm;
  options.particles.seed = seed;
  const Status status = RunSimulatedExperiment(scenario, {}, options, seed, &result);
  EXPECT_TRUE(status.ok()) << status.message();
  std::printf("%s seed %llu: mean %.4f max %.4f m, dead reckoning final %.3f m, %d landmarks\n",
              AlgorithmName(algorithm).c_str(), static_cast<unsigned long long>(seed),
              result.trajectory.mean_abs_error_m, result.trajectory.max_abs_error_m,
              result.trajectory.dead_reckoning_final_error_m, result.map.landmarks_mapped);
  return result;
}

class CaseStudyOneTest : public ::testing::TestWithParam<uint64_t> {};

// Issue target: mean <= 0.02 m, max <= 0.05 m with Hokuyo-like noise (10 mm per beam) and
// odometry that drifts >= 0.3 m over ten laps; SLAM >= 5x better than dead reckoning at the end;
// every cylinder mapped once, nothing false.
TEST_P(CaseStudyOneTest, EkfMeetsThePaperTargets) {
  const core::Scenario scenario = core::CaseStudyOne();
  ASSERT_GE(scenario.laser.range_sigma_m, 0.01);
  const ExperimentResult result = RunScenario(scenario, GetParam());
  EXPECT_GE(result.trajectory.dead_reckoning_final_error_m, 0.3);
  EXPECT_LE(result.trajectory.mean_abs_error_m, 0.02);
  EXPECT_LE(result.trajectory.max_abs_error_m, 0.05);
  EXPECT_GE(result.trajectory.dead_reckoning_final_error_m, 5.0 * result.trajectory.final_error_m);
  EXPECT_EQ(result.map.landmarks_matched, 10);
  EXPECT_EQ(result.map.false_landmarks, 0);
  EXPECT_EQ(result.map.doubled_landmarks, 0);
  EXPECT_LE(result.map.max_error_m, 0.05);
}

INSTANTIATE_TEST_SUITE_P(Seeds, CaseStudyOneTest, ::testing::Values(1, 2, 3, 4, 5));

// Issue targets for the particle filters, seeds 1-5 (the filter seeded like the simulator):
// MPF mean <= 0.03 m and max <= 0.08 m (the paper: 0.04 m and 0.19 m); FastSLAM 2.0 on average
// within 20 % of EKF's mean error over the same runs. Every cylinder mapped once, nothing false.
TEST(CaseStudyOneParticleFiltersTest, MpfAndFastSlam2MeetThePaperTargets) {
  const core::Scenario scenario = core::CaseStudyOne();
  double ekf_sum = 0.0, fastslam_sum = 0.0;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const ExperimentResult mpf = RunScenario(scenario, seed, Algorithm::kMpf);
    EXPECT_LE(mpf.trajectory.mean_abs_error_m, 0.03) << "seed " << seed;
    EXPECT_LE(mpf.trajectory.max_abs_error_m, 0.08) << "seed " << seed;
    const ExperimentResult fastslam = RunScenario(scenario, seed, Algorithm::kFastSlam2);
    EXPECT_LE(fastslam.trajectory.mean_abs_error_m, 0.03) << "seed " << seed;
    EXPECT_LE(fastslam.trajectory.max_abs_error_m, 0.08) << "seed " << seed;
    for (const ExperimentResult* result : {&mpf, &fastslam}) {
      EXPECT_EQ(result->map.landmarks_matched, 10) << "seed " << seed;
      EXPECT_EQ(result->map.false_landmarks + result->map.doubled_landmarks, 0) << "seed " << seed;
      EXPECT_LE(result->map.max_error_m, 0.05) << "seed " << seed;
    }
    ekf_sum += RunScenario(scenario, seed).trajectory.mean_abs_error_m;
    fastslam_sum += fastslam.trajectory.mean_abs_error_m;
  }
  std::printf("mean over seeds: ekf %.4f fastslam2 %.4f (ratio %.2f)\n", ekf_sum / 5,
              fastslam_sum / 5, fastslam_sum / ekf_sum);
  EXPECT_LE(fastslam_sum, 1.2 * ekf_sum);
}

// Over seeds 1-5, not one lucky seed. Both particle filters lose the loop on some draws
// (particle depletion; with the portable sampler: FastSLAM 2.0 seeds 1 and 4 end 0.17-0.21 m
// off, MPF seed 5 0.35 m off with 3 posts doubled), so what holds is the typical run: the
// median errors, and every post mapped once in at least 4 of the 5 runs.
TEST(FourByFourLoopTest, ParticleFiltersCloseTheLoopAndMapEveryPostOnce) {
  for (const Algorithm algorithm : {Algorithm::kMpf, Algorithm::kFastSlam2}) {
    std::vector<double> max_errors, final_errors;
    int clean_maps = 0;
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      const ExperimentResult result = RunScenario(core::FourByFourLoop(), seed, algorithm);
      max_errors.push_back(result.trajectory.max_abs_error_m);
      final_errors.push_back(result.trajectory.final_error_m);
      clean_maps += result.map.landmarks_matched == 10 &&
                    result.map.false_landmarks + result.map.doubled_landmarks == 0;
    }
    std::sort(max_errors.begin(), max_errors.end());
    std::sort(final_errors.begin(), final_errors.end());
    EXPECT_LE(max_errors[2], 0.08) << AlgorithmName(algorithm);
    EXPECT_LE(final_errors[2], 0.03) << AlgorithmName(algorithm);
    EXPECT_GE(clean_maps, 4) << AlgorithmName(algorithm);
  }
}

TEST(CaseStudyOneWithWallsTest, WallsAndBoxesDoNotBecomeLandmarks) {
  const ExperimentResult result = RunScenario(core::CaseStudyOneWithWalls(), 1);
  EXPECT_EQ(result.map.landmarks_matched, 10);
  EXPECT_EQ(result.map.false_landmarks, 0);
  EXPECT_EQ(result.map.doubled_landmarks, 0);
  EXPECT_LE(result.trajectory.max_abs_error_m, 0.05);
}

// Posts that are cylinders and reflectors at once (the ACFR setup), both extractors on: each
// post is observed once per scan (fused), mapped once, and the run is healthy.
TEST(CaseStudyOneReflectivePostsTest, EveryPostIsMappedOnceAndTheRunIsConsistent) {
  const core::Scenario scenario = core::CaseStudyOne();
  core::SimulatorOptions simulator;
  simulator.reflective_posts = true;
  PipelineOptions options = DefaultPipelineOptions(scenario);
  options.extractors = {core::CylinderExtractorOptions{}, core::ReflectorExtractorOptions{}};
  ExperimentResult result;
  ASSERT_TRUE(RunSimulatedExperiment(scenario, simulator, options, 1, &result).ok());
  EXPECT_EQ(result.map.landmarks_matched, 10);
  EXPECT_EQ(result.map.false_landmarks + result.map.doubled_landmarks, 0);
  EXPECT_LE(result.map.max_error_m, 0.15);
  EXPECT_EQ(result.consistency.state, core::HealthState::kConsistent) << result.consistency.reason;
  EXPECT_GT(result.counts.fused_detections, 0);
}

TEST(FourByFourLoopTest, ClosesTheLoopFiveTimesAndMapsEveryPostOnce) {
  const ExperimentResult result = RunScenario(core::FourByFourLoop(), 1);
  EXPECT_LE(result.trajectory.max_abs_error_m, 0.08);
  EXPECT_LE(result.trajectory.final_error_m, 0.03);
  EXPECT_EQ(result.map.landmarks_matched, 10);
  EXPECT_EQ(result.map.false_landmarks + result.map.doubled_landmarks, 0);
  EXPECT_LE(result.map.max_error_m, 0.05);
}

TEST(GeneratedWorldTest, MapsAHundredLandmarksAlongALawnmowerPath) {
  core::Scenario scenario = core::GeneratedWorld(100, 2.0, 9);
  ExperimentResult result;
  core::SimulatorOptions simulator;
  simulator.speed_mps = 0.5;
  simulator.max_turn_rate_rad_s = 0.5;
  ASSERT_TRUE(
      RunSimulatedExperiment(scenario, simulator, DefaultPipelineOptions(scenario), 9, &result)
          .ok());
  std::printf("generated-100: mean %.4f max %.4f m, %d of %d matched, %d false\n",
              result.trajectory.mean_abs_error_m, result.trajectory.max_abs_error_m,
              result.map.landmarks_matched, result.map.true_landmarks, result.map.false_landmarks);
  EXPECT_GE(result.map.landmarks_matched, 95);
  EXPECT_EQ(result.map.false_landmarks + result.map.doubled_landmarks, 0);
  // Mostly exploration (adjacent lanes share landmarks, no long loop closes): error grows.
  EXPECT_LE(result.trajectory.max_abs_error_m, 0.25);
}

}  // namespace
}  // namespace rsp::testing
