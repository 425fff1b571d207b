// Sessions that start from a saved map: localization on it (with and without a start pose, a
// wrong start found out), continuing it, and a snapshot taken mid-search.
#include <gtest/gtest.h>

#include <cmath>

#include "core/eval/experiment.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace rsp::core {
namespace {

// Relocalization scaled to the simulated worlds: posts about 1 m apart, a laser of 1 to 2 m
// with 1 cm noise.
PipelineOptions Options(const Scenario& scenario) {
  PipelineOptions options = DefaultPipelineOptions(scenario);
  options.relocalization.window_scans = 30;  // 3 s, 0.6 m of driving.
  options.relocalization.pair_tolerance_m = 0.05;
  options.relocalization.inlier_gate_m = 0.1;
  options.relocalization.min_inliers = 5;  // Distinct posts.
  return options;
}

// The confirmed landmarks of one EKF mapping run (seed 1) of `scenario`.
std::vector<LandmarkEstimate> MapOf(const Scenario& scenario) {
  ExperimentResult mapped;
  EXPECT_TRUE(
      RunSimulatedExperiment(scenario, {}, DefaultPipelineOptions(scenario), 1, &mapped).ok());
  std::vector<LandmarkEstimate> map;
  for (const LandmarkEstimate& landmark : mapped.final_estimate.landmarks) {
    if (landmark.status == LandmarkStatus::kConfirmed) map.push_back(landmark);
  }
  return map;
}

// Largest position error over the samples from `from_time` on.
double MaxErrorFrom(const ExperimentResult& result, double from_time) {
  double worst = 0;
  for (const auto& sample : result.samples) {
    if (sample.time < from_time) continue;
    worst = std::max(worst, (sample.estimate.translation() - sample.truth.translation()).norm());
  }
  return worst;
}

// Localization without a start pose (or with a wrong one) on a world without symmetries: 49
// posts on a jittered 1 m grid, driven along lanes. (Case Study One's posts are laid out almost
// symmetrically under a half turn: the search rightly finds two poses equally good there.)
TEST(RelocalizationTest, WithoutAStartPoseTheRobotIsFoundOnTheMap) {
  const Scenario scenario = GeneratedWorld(49, 1.0, 4);
  const std::vector<LandmarkEstimate> map = MapOf(scenario);
  ASSERT_GE(map.size(), 45u);
  ExperimentStart start;
  start.map = {MapMode::kLocalization, map, true};
  start.initial.emplace();  // The filter starts at the origin, knowing nothing.
  start.initial->pose = {-3.0, 2.0, 1.0};
  start.initial->covariance = Eigen::Matrix3d::Identity() * 100.0;
  ExperimentResult result;
  ASSERT_TRUE(RunSimulatedExperiment(scenario, {}, Options(scenario), 2, &result, start).ok());
  ASSERT_TRUE(result.relocalization.has_value());
  const RelocalizationStatus& status = *result.relocalization;
  ASSERT_TRUE(status.first_lock_time.has_value()) << status.last_event;
  EXPECT_EQ(status.state, LocalizationState::kLocked) << status.last_event;
  EXPECT_EQ(status.lost_locks, 0) << status.last_event;
  EXPECT_LT(*status.first_lock_time, 10.0) << status.last_event;
  EXPECT_LT(MaxErrorFrom(result, *status.first_lock_time + 2.0), 0.15);
}

TEST(RelocalizationTest, AWrongStartPoseIsReportedAsALostLockAndTheRobotIsFoundAgain) {
  const Scenario scenario = GeneratedWorld(49, 1.0, 4);
  ExperimentStart start;
  start.map = {MapMode::kLocalization, MapOf(scenario)};
  start.initial.emplace();
  start.initial->pose = {scenario.initial_pose.x + 1.5, scenario.initial_pose.y + 2.0,
                         scenario.initial_pose.theta + 1.2};
  start.initial->covariance = Eigen::Matrix3d::Identity() * 1e-4;  // Confidently wrong.
  ExperimentResult result;
  ASSERT_TRUE(RunSimulatedExperiment(scenario, {}, Options(scenario), 2, &result, start).ok());
  ASSERT_TRUE(result.relocalization.has_value());
  const RelocalizationStatus& status = *result.relocalization;
  EXPECT_GE(status.lost_locks, 1) << status.last_event;
  ASSERT_GE(status.locks, 1) << status.last_event;
  EXPECT_EQ(status.state, LocalizationState::kLocked) << status.last_event;
  EXPECT_LT(MaxErrorFrom(result, *status.last_lock_time + 2.0), 0.15);
}

// Case Study One mapped once with the EKF: the saved map every test starts from.
class SavedMapTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scenario_ = new Scenario(CaseStudyOne());
    map_ = new std::vector<LandmarkEstimate>(MapOf(*scenario_));
    ASSERT_GE(map_->size(), 10u);
  }
  static void TearDownTestSuite() {
    delete scenario_;
    delete map_;
  }

  // A second run over the same course (other noise: seed 2) from the saved map.
  static ExperimentResult RunOnMap(MapMode mode, const std::optional<PoseEstimate>& initial,
                                   bool pose_unknown = false) {
    ExperimentStart start;
    start.map = {mode, *map_, pose_unknown};
    start.initial = initial;
    ExperimentResult result;
    EXPECT_TRUE(
        RunSimulatedExperiment(*scenario_, {}, Options(*scenario_), 2, &result, start).ok());
    return result;
  }

  static Scenario* scenario_;
  static std::vector<LandmarkEstimate>* map_;
};

Scenario* SavedMapTest::scenario_ = nullptr;
std::vector<LandmarkEstimate>* SavedMapTest::map_ = nullptr;

TEST_F(SavedMapTest, LocalizationTracksTheRobotAndLeavesTheMapAsLoaded) {
  const ExperimentResult result = RunOnMap(MapMode::kLocalization, std::nullopt);
  EXPECT_LT(result.trajectory.max_abs_error_m, 0.25);
  EXPECT_GT(result.counts.matched, result.counts.observations / 2);
  // Not a landmark added, removed or moved.
  ASSERT_EQ(result.final_estimate.landmarks.size(), map_->size());
  for (size_t k = 0; k < map_->size(); ++k) {
    EXPECT_EQ(result.final_estimate.landmarks[k].id, (*map_)[k].id);
    EXPECT_EQ(result.final_estimate.landmarks[k].position, (*map_)[k].position);
  }
  ASSERT_TRUE(result.relocalization.has_value());
  EXPECT_EQ(result.relocalization->state, LocalizationState::kLocked);
  EXPECT_EQ(result.relocalization->lost_locks, 0);
}

TEST_F(SavedMapTest, ContinuingKeepsTheSavedLandmarksAndAddsNoDoubles) {
  for (const Algorithm algorithm : {Algorithm::kEkf, Algorithm::kMpf, Algorithm::kFastSlam2}) {
    SCOPED_TRACE(AlgorithmName(algorithm));
    PipelineOptions options = DefaultPipelineOptions(*scenario_);
    options.algorithm = algorithm;
    std::unique_ptr<SlamPipeline> pipeline;
    PoseEstimate initial;
    initial.pose = scenario_->initial_pose;
    ASSERT_TRUE(
        SlamPipeline::Create(options, initial, &pipeline, {MapMode::kContinue, *map_}).ok());
    // Before a step: the map as saved, ids, positions and covariances.
    const auto seeded = pipeline->confirmed_landmarks();
    ASSERT_EQ(seeded.size(), map_->size());
    for (size_t k = 0; k < seeded.size(); ++k) {
      EXPECT_EQ(seeded[k].id, (*map_)[k].id);
      if (algorithm != Algorithm::kMpf) {  // MPF draws its particles from the Gaussian.
        EXPECT_EQ(seeded[k].position, (*map_)[k].position);
        EXPECT_EQ(seeded[k].covariance, (*map_)[k].covariance);
      } else {
        EXPECT_LT((seeded[k].position - (*map_)[k].position).norm(), 0.05);
      }
    }
    ExperimentStart start;
    start.map = {MapMode::kContinue, *map_};
    ExperimentResult result;
    ASSERT_TRUE(RunSimulatedExperiment(*scenario_, {}, options, 2, &result, start).ok());
    EXPECT_EQ(result.map.doubled_landmarks, 0);
    EXPECT_LE(result.map.landmarks_mapped, static_cast<int>(map_->size()) + 1);
    EXPECT_LT(result.trajectory.max_abs_error_m, 0.3);
  }
}

TEST_F(SavedMapTest, ABadSavedMapOrAModeMismatchIsRefused) {
  const PipelineOptions options = DefaultPipelineOptions(*scenario_);
  std::unique_ptr<SlamPipeline> pipeline;
  std::vector<LandmarkEstimate> bad = *map_;
  bad[1].id = bad[0].id;
  EXPECT_EQ(SlamPipeline::Create(options, {}, &pipeline, {MapMode::kLocalization, bad}).code(),
            StatusCode::kInvalidArgument);
  bad = *map_;
  bad[0].covariance(0, 1) = 1.0;  // Not positive semi-definite.
  EXPECT_EQ(SlamPipeline::Create(options, {}, &pipeline, {MapMode::kContinue, bad}).code(),
            StatusCode::kInvalidArgument);
  bad = *map_;
  bad[0].position.x() = std::nan("");
  EXPECT_EQ(SlamPipeline::Create(options, {}, &pipeline, {MapMode::kContinue, bad}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(SlamPipeline::Create(options, {}, &pipeline, {MapMode::kContinue, *map_, true}).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(SlamPipeline::Create(options, {}, &pipeline, {MapMode::kMapping, *map_}).code(),
            StatusCode::kInvalidArgument);
}

TEST(RelocalizationTest, ASnapshotTakenWhileSearchingGoesOnBitForBit) {
  const Scenario scenario = GeneratedWorld(49, 1.0, 4);
  const PipelineOptions options = Options(scenario);
  const StartingMap map{MapMode::kLocalization, MapOf(scenario), true};
  std::unique_ptr<SlamPipeline> whole, restored;
  ASSERT_TRUE(SlamPipeline::Create(options, {}, &whole, map).ok());
  Simulator sim(scenario, {}, 3);
  SimulationStep step;
  const auto feed = [&](SlamPipeline* pipeline) {
    if (step.scan) {
      ASSERT_TRUE(pipeline->AddScan(*step.scan).ok());
    }
    ASSERT_TRUE(pipeline->AddOdometry(step.odometry).ok());
  };
  for (int k = 0; k < 20 && sim.Next(&step); ++k) feed(whole.get());  // 2 scans in.
  ASSERT_FALSE(whole->relocalization()->first_lock_time.has_value());
  StateWriter saved;
  ASSERT_TRUE(whole->SaveState(&saved));
  ASSERT_TRUE(SlamPipeline::Create(options, {}, &restored, map).ok());
  StateReader reader(saved.bytes());
  ASSERT_TRUE(restored->LoadState(&reader).ok());
  EXPECT_TRUE(reader.done());
  while (sim.Next(&step)) {
    feed(whole.get());
    feed(restored.get());
  }
  EXPECT_EQ(whole->pose().pose.vector(), restored->pose().pose.vector());
  EXPECT_EQ(whole->pose().covariance, restored->pose().covariance);
  EXPECT_EQ(whole->relocalization()->locks, 1);
  EXPECT_EQ(whole->relocalization()->locks, restored->relocalization()->locks);
  EXPECT_EQ(whole->relocalization()->last_event, restored->relocalization()->last_event);
}

}  // namespace
}  // namespace rsp::core
