#include "core/pipeline/slam_pipeline.h"

#include <gtest/gtest.h>

#include <limits>

#include "core/eval/experiment.h"
#include "core/sim/simulator.h"

namespace rsp::core {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::unique_ptr<SlamPipeline> MakePipeline(const PipelineOptions& options,
                                           const Pose2& start = {}) {
  std::unique_ptr<SlamPipeline> pipeline;
  const Status status =
      SlamPipeline::Create(options, {start, Eigen::Matrix3d::Identity() * 1e-8}, &pipeline);
  EXPECT_TRUE(status.ok()) << status.message();
  return pipeline;
}

RangeBearing Observation(double range, double bearing) {
  RangeBearing z;
  z.range = range;
  z.bearing = bearing;
  z.covariance = Eigen::Matrix2d::Identity() * 1e-6;
  return z;
}

void ExpectSameEstimate(const SlamEstimate& a, const SlamEstimate& b) {
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.pose.pose.vector(), b.pose.pose.vector());
  EXPECT_EQ(a.pose.covariance, b.pose.covariance);
  ASSERT_EQ(a.landmarks.size(), b.landmarks.size());
  for (size_t k = 0; k < a.landmarks.size(); ++k) {
    EXPECT_EQ(a.landmarks[k].id, b.landmarks[k].id);
    EXPECT_EQ(a.landmarks[k].position, b.landmarks[k].position);
    EXPECT_EQ(a.landmarks[k].covariance, b.landmarks[k].covariance);
  }
}

TEST(SlamPipelineTest, CreateRejectsInvalidOptionsNamingTheField) {
  PipelineOptions options;
  options.laser.max_range_m = -1.0;
  std::unique_ptr<SlamPipeline> pipeline;
  const Status status = SlamPipeline::Create(options, {}, &pipeline);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("laser.max_range_m"), std::string::npos);
  EXPECT_EQ(pipeline, nullptr);
}

// Finite but absurd: 1e308 passes isfinite, and its square in a covariance is Inf (the health
// state said CONSISTENT on the NaN covariances that followed).
TEST(SlamPipelineTest, ValuesWhoseProductsOverflowAreRefused) {
  std::unique_ptr<SlamPipeline> pipeline;
  PoseEstimate initial;
  initial.covariance = Eigen::Matrix3d::Identity() * 1e308;
  Status status = SlamPipeline::Create(PipelineOptions{}, initial, &pipeline);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("covariance entries be at most 1e8"), std::string::npos)
      << status.message();
  PipelineOptions options;
  options.laser.robot_T_sensor = {1e308, 0.0, 0.0};
  status = SlamPipeline::Create(options, {}, &pipeline);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("laser.robot_t_sensor must be within 100 m"), std::string::npos)
      << status.message();
  EXPECT_EQ(pipeline, nullptr);
  initial.covariance = Eigen::Matrix3d::Identity() * 1e4;  // A 100 m sigma is a real start.
  EXPECT_TRUE(SlamPipeline::Create(PipelineOptions{}, initial, &pipeline).ok());
}

TEST(SlamPipelineTest, InterpolatingScanWaitsForOdometryAndIsAppliedAtItsOwnTime) {
  PipelineOptions options;
  options.scan_timing = ScanTiming::kInterpolate;
  options.maintenance.promote_after_sightings = 1;
  options.laser.max_range_m = 4.0;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  // At t = 0.5 the robot is at x = 0.5 and sees a landmark 1.5 m ahead, i.e. at x = 2.
  ASSERT_TRUE(pipeline->AddObservations({0.5, {Observation(1.5, 0.0)}}).ok());
  EXPECT_EQ(pipeline->Estimate().landmarks.size(), 0u);  // Waiting for odometry past t = 0.5.
  ASSERT_TRUE(pipeline->AddOdometry({1.0, {1.0, 0, 0}}).ok());
  const SlamEstimate estimate = pipeline->Estimate();
  ASSERT_EQ(estimate.landmarks.size(), 1u);
  EXPECT_NEAR(estimate.landmarks[0].position.x(), 2.0, 1e-9);
  EXPECT_NEAR(estimate.pose.pose.x, 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(estimate.time, 1.0);
}

TEST(SlamPipelineTest, ExtrapolatingScanIsAppliedAtOnceAndTheTotalMotionIsKept) {
  PipelineOptions options;
  options.maintenance.promote_after_sightings = 1;
  options.laser.max_range_m = 4.0;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({1.0, {1.0, 0, 0}}).ok());  // 1 m/s.
  // At t = 1.04 the robot is extrapolated to x = 1.04 and sees a landmark 1.5 m ahead.
  ASSERT_TRUE(pipeline->AddObservations({1.04, {Observation(1.5, 0.0)}}).ok());
  SlamEstimate estimate = pipeline->Estimate();
  ASSERT_EQ(estimate.landmarks.size(), 1u);
  EXPECT_NEAR(estimate.landmarks[0].position.x(), 2.54, 1e-9);
  EXPECT_DOUBLE_EQ(estimate.time, 1.04);
  EXPECT_NEAR(estimate.pose.pose.x, 1.04, 1e-9);
  // The robot actually slowed down: the odometry's total motion wins, nothing is counted twice.
  ASSERT_TRUE(pipeline->AddOdometry({1.1, {1.05, 0, 0}}).ok());
  estimate = pipeline->Estimate();
  EXPECT_NEAR(estimate.pose.pose.x, 1.05, 1e-9);
  EXPECT_DOUBLE_EQ(estimate.time, 1.1);
}

TEST(SlamPipelineTest, ScanFarPastTheLastOdometryWaitsEvenWhenExtrapolating) {
  PipelineOptions options;
  options.maintenance.promote_after_sightings = 1;
  options.laser.max_range_m = 4.0;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({1.0, {1.0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddObservations({1.5, {Observation(1.5, 0.0)}}).ok());
  EXPECT_EQ(pipeline->Estimate().landmarks.size(), 0u);  // 0.5 s > max_extrapolation_s.
  ASSERT_TRUE(pipeline->AddOdometry({2.0, {2.0, 0, 0}}).ok());
  ASSERT_EQ(pipeline->Estimate().landmarks.size(), 1u);
  EXPECT_NEAR(pipeline->Estimate().landmarks[0].position.x(), 3.0, 1e-9);
}

// One glitched clock must not brick a session: the jump is rejected alone and the next valid
// input goes on (it used to be taken, and everything after it was "going backwards").
TEST(SlamPipelineTest, ATimeJumpBeyondTheBoundIsRejectedAloneAndTheSessionGoesOn) {
  PipelineOptions options;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({0.01, {0.001, 0, 0}}).ok());
  const Status jump = pipeline->AddOdometry({1e300, {0.002, 0, 0}});
  EXPECT_EQ(jump.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(jump.message().find("beyond"), std::string::npos) << jump.message();
  LaserScan ahead;
  ahead.time = 1e6;
  EXPECT_NE(pipeline->AddScan(ahead).message().find("max_time_jump_s"), std::string::npos);
  EXPECT_EQ(pipeline->AddObservations({1e6, {Observation(1.0, 0.0)}}).code(),
            StatusCode::kInvalidArgument);
  ASSERT_TRUE(pipeline->AddOdometry({0.02, {0.002, 0, 0}}).ok());
  EXPECT_NEAR(pipeline->pose().pose.x, 0.002, 1e-12);
  EXPECT_EQ(pipeline->counts().rejected_inputs, 3);
  // A gap inside the bound is data, not a glitch.
  ASSERT_TRUE(pipeline->AddOdometry({0.02 + options.max_time_jump_s, {0.003, 0, 0}}).ok());
}

// A robot that paused (or a link that stalled) for longer than the bound: the jump is taken
// once time_jump_confirmations inputs in a row agree on the new time, as a gap; the inputs
// after it are applied, and no number of 1e300s is ever taken.
TEST(SlamPipelineTest, AConfirmedTimeJumpIsAGapAndTheSessionGoesOnAfterIt) {
  PipelineOptions options;
  options.max_time_jump_s = 10.0;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({0.01, {0.001, 0, 0}}).ok());
  for (int k = 0; k < 5; ++k) {
    EXPECT_NE(pipeline->AddOdometry({1e300, {0.002, 0, 0}}).message().find("beyond"),
              std::string::npos);
  }
  // 25 s later: the first two are held back, the third confirms.
  const Status first = pipeline->AddOdometry({25.0, {0.5, 0, 0}});
  EXPECT_EQ(first.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(first.message().find("1 so far"), std::string::npos) << first.message();
  LaserScan scan;
  scan.time = 25.05;
  EXPECT_NE(pipeline->AddScan(scan).message().find("2 so far"), std::string::npos);
  EXPECT_EQ(pipeline->counts().time_gaps, 0);
  ASSERT_TRUE(pipeline->AddOdometry({25.1, {0.6, 0, 0}}).ok());
  EXPECT_EQ(pipeline->counts().time_gaps, 1);
  EXPECT_NEAR(pipeline->pose().pose.x, 0.6, 1e-12) << "odometry measures the gap's motion";
  ASSERT_TRUE(pipeline->AddOdometry({25.2, {0.7, 0, 0}}).ok());
  EXPECT_EQ(pipeline->time(), 25.2);
  EXPECT_EQ(pipeline->counts().rejected_inputs, 7);

  // Inputs that do not agree with each other confirm nothing.
  EXPECT_FALSE(pipeline->AddOdometry({100.0, {0.8, 0, 0}}).ok());
  EXPECT_FALSE(pipeline->AddOdometry({200.0, {0.8, 0, 0}}).ok());
  EXPECT_FALSE(pipeline->AddOdometry({300.0, {0.8, 0, 0}}).ok());
  EXPECT_EQ(pipeline->counts().time_gaps, 1);
}

// The unconfirmed jump is part of the state: a snapshot between its inputs restores it.
TEST(SlamPipelineTest, AnUnconfirmedTimeJumpSurvivesASnapshot) {
  PipelineOptions options;
  options.max_time_jump_s = 10.0;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({0.01, {0.001, 0, 0}}).ok());
  EXPECT_FALSE(pipeline->AddOdometry({25.0, {0.5, 0, 0}}).ok());
  EXPECT_FALSE(pipeline->AddOdometry({25.05, {0.55, 0, 0}}).ok());
  StateWriter out;
  ASSERT_TRUE(pipeline->SaveState(&out));
  const std::string bytes = out.Take();
  StateReader in(bytes);
  in.set_layout(kStateLayout);
  auto restored = MakePipeline(options);
  ASSERT_TRUE(restored->LoadState(&in).ok());
  ASSERT_TRUE(restored->AddOdometry({25.1, {0.6, 0, 0}}).ok());
  EXPECT_EQ(restored->counts().time_gaps, 1);
}

TEST(SlamPipelineTest, ControlsAreHeldUntilTheNextOne) {
  PipelineOptions options;
  options.motion.type = MotionModelType::kVelocity;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddControl({0.0, {1.0, 0.0}}).ok());
  ASSERT_TRUE(pipeline->AddControl({2.0, {0.0, 0.0}}).ok());
  EXPECT_NEAR(pipeline->pose().pose.x, 2.0, 1e-12);
  EXPECT_EQ(pipeline->AddControl({2.0, {0.0, 0.0}}).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(pipeline->AddControl({3.0, {kNan, 0.0}}).code(), StatusCode::kInvalidArgument);
}

TEST(SlamPipelineTest, OneSessionTakesOdometryPosesOrControlsNotBoth) {
  PipelineOptions options;
  auto by_odometry = MakePipeline(options);
  EXPECT_FALSE(by_odometry->AddOdometry({0.0, {kNan, 0, 0}}).ok());  // Not accepted: no choice.
  ASSERT_TRUE(by_odometry->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(by_odometry->AddOdometry({1.0, {0.5, 0, 0}}).ok());
  const Status control = by_odometry->AddControl({1.5, {1.0, 0.0}});
  EXPECT_EQ(control.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(control.message().find("odometry poses"), std::string::npos) << control.message();
  ASSERT_TRUE(by_odometry->AddOdometry({2.0, {1.0, 0, 0}}).ok());
  EXPECT_NEAR(by_odometry->pose().pose.x, 1.0, 1e-12) << "the control moved nothing";
  EXPECT_EQ(by_odometry->counts().rejected_inputs, 2);

  options.motion.type = MotionModelType::kVelocity;
  auto by_controls = MakePipeline(options);
  ASSERT_TRUE(by_controls->AddControl({0.0, {1.0, 0.0}}).ok());
  EXPECT_EQ(by_controls->AddOdometry({0.5, {3.0, 0, 0}}).code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(by_controls->AddControl({1.0, {0.0, 0.0}}).ok());
  EXPECT_NEAR(by_controls->pose().pose.x, 1.0, 1e-12);
}

TEST(SlamPipelineTest, ObservationsTooFarBehindTheFilterAreRejected) {
  PipelineOptions options;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddOdometry({1.0, {0.1, 0, 0}}).ok());
  const Status status = pipeline->AddObservations({0.5, {Observation(0.5, 0.0)}});
  EXPECT_EQ(status.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("max_observation_lag_s"), std::string::npos);
  EXPECT_TRUE(pipeline->AddObservations({0.95, {Observation(0.5, 0.0)}}).ok());
  EXPECT_EQ(pipeline->AddObservations({0.95, {}}).code(), StatusCode::kFailedPrecondition);
}

TEST(SlamPipelineTest, PreExtractedObservationsOutsideTheLaserRangeAreNotUsed) {
  PipelineOptions options;  // Usable range 0.02-1 m.
  options.maintenance.promote_after_sightings = 1;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(
      pipeline
          ->AddObservations(
              {0.0, {Observation(0.5, 0.0), Observation(3.0, 0.5), Observation(0.01, -0.5)}})
          .ok());
  EXPECT_EQ(pipeline->counts().observations, 1);
  EXPECT_EQ(pipeline->counts().out_of_range_observations, 2);
  EXPECT_EQ(pipeline->Estimate().landmarks.size(), 1u);
}

TEST(SlamPipelineTest, ObservationsWithoutCovarianceGetTheConfiguredNoise) {
  ObservationNoiseOptions noise;
  LaserOptions laser;
  laser.range_sigma_m = 0.02;
  EXPECT_EQ(noise.Covariance(laser),
            Eigen::Vector2d(0.02 * 0.02, 0.01 * 0.01).asDiagonal().toDenseMatrix());
  noise.range_sigma_m = 0.3;
  noise.bearing_sigma_rad = 0.05;
  EXPECT_TRUE(noise.Covariance(laser).isApprox(
      Eigen::Vector2d(0.09, 0.0025).asDiagonal().toDenseMatrix(), 1e-12));
  noise.bearing_sigma_rad = 0.0;
  EXPECT_EQ(noise.Validate().code(), StatusCode::kInvalidArgument);
}

// Bad inputs in the middle of a good run are rejected and change nothing: the final estimate
// is bit-identical to the run without them.
TEST(SlamPipelineTest, BadInputMidRunLeavesTheEstimateIdentical) {
  const Scenario scenario = CaseStudyOne();
  const PipelineOptions options = DefaultPipelineOptions(scenario);
  auto clean = MakePipeline(options, scenario.initial_pose);
  auto dirty = MakePipeline(options, scenario.initial_pose);
  Simulator simulator(scenario, {}, 5);
  SimulationStep step;
  int scans = 0, rejected = 0;
  while (simulator.Next(&step) && step.time < 30.0) {
    for (SlamPipeline* pipeline : {clean.get(), dirty.get()}) {
      if (step.scan) {
        ASSERT_TRUE(pipeline->AddScan(*step.scan).ok());
      }
      ASSERT_TRUE(pipeline->AddOdometry(step.odometry).ok());
    }
    if (!step.scan || ++scans % 25 != 0) continue;
    const SlamEstimate before = dirty->Estimate();
    LaserScan nan_scan = *step.scan;
    nan_scan.time += 0.05;
    nan_scan.ranges[100] = kNan;
    LaserScan short_scan = *step.scan;
    short_scan.time += 0.05;
    short_scan.ranges.resize(10);
    LaserScan old_scan = *step.scan;  // Same time as the last one: not advancing.
    OdometryPose backwards = step.odometry;
    backwards.time -= 0.5;
    OdometryPose nan_odometry = step.odometry;
    nan_odometry.time += 0.001;
    nan_odometry.pose.x = kNan;
    RangeBearing bad_covariance = Observation(0.5, 0.1);
    bad_covariance.covariance(1, 1) = -1.0;
    EXPECT_EQ(dirty->AddScan(nan_scan).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(dirty->AddScan(short_scan).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(dirty->AddScan(old_scan).code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ(dirty->AddOdometry(backwards).code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ(dirty->AddOdometry(step.odometry).code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ(dirty->AddOdometry(nan_odometry).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(dirty->AddObservations({step.time + 0.05, {bad_covariance}}).code(),
              StatusCode::kInvalidArgument);
    rejected += 7;
    ExpectSameEstimate(before, dirty->Estimate());
  }
  ASSERT_GT(rejected, 0);
  EXPECT_EQ(dirty->counts().rejected_inputs, rejected);
  EXPECT_GT(clean->Estimate().landmarks.size(), 0u);
  ExpectSameEstimate(clean->Estimate(), dirty->Estimate());
}

TEST(SlamPipelineTest, FlushAppliesObservationsThatNoOdometryCovers) {
  PipelineOptions options;
  options.maintenance.promote_after_sightings = 1;
  auto pipeline = MakePipeline(options);
  ASSERT_TRUE(pipeline->AddOdometry({0.0, {0, 0, 0}}).ok());
  ASSERT_TRUE(pipeline->AddObservations({0.1, {Observation(0.5, 0.0)}}).ok());
  pipeline->Flush();
  EXPECT_EQ(pipeline->Estimate().landmarks.size(), 1u);
  EXPECT_EQ(pipeline->counts().applied_without_motion, 1);
}

}  // namespace
}  // namespace rsp::core
