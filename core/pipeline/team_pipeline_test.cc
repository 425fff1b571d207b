#include "core/pipeline/team_pipeline.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <random>

#include "core/common/state_io.h"
#include "core/eval/experiment.h"
#include "core/motion/motion_model.h"
#include "core/observation/range_bearing_model.h"
#include "core/sim/simulator.h"
#include "core/testing/numeric_diff.h"

namespace rsp::core {
namespace {

constexpr int kR = EkfSlam::kRobot;

RangeBearing Sighting(double range, double bearing, const Eigen::Matrix2d& covariance) {
  RangeBearing z;
  z.range = range;
  z.bearing = bearing;
  z.covariance = covariance;
  return z;
}

// Two robots and three landmarks, each robot moved and corrected so that P is dense.
struct TwoRobots {
  TwoRobots() : sensor({0.12, 0.03, 0.05}) {
    CalibrationSetup calibration;
    calibration.options.odometry = true;
    calibration.options.range_bias = true;
    ekf = std::make_unique<EkfSlam>(
        std::vector<PoseEstimate>{{{0.0, 0.0, 0.1}, Eigen::Matrix3d::Identity() * 1e-3},
                                  {{1.5, 0.4, 2.0}, Eigen::Matrix3d::Identity() * 2e-3}},
        MakeMotionModel({}), MotionNoiseOptions{}, sensor, calibration);
    const Eigen::Matrix2d R = Eigen::Vector2d(1e-4, 1e-3).asDiagonal();
    for (int step = 0; step < 3; ++step) {
      for (int robot = 0; robot < 2; ++robot) {
        ekf->SelectRobot(robot);
        for (int k = 0; k < 5; ++k) ekf->Predict({0.05, 0.02 * (robot + 1)}, 0.1);
        if (step == 0) {
          ekf->AddLandmark(Sighting(1.0 + 0.3 * robot, 0.2 - 0.4 * robot, R));
        } else {
          RangeBearing z = Sighting(1.0, 0.1, R);
          const LandmarkPrediction p = ekf->PredictObservation(ekf->landmarks()[robot].id);
          z.range = p.z_hat.x() + 0.02;
          z.bearing = p.z_hat.y() - 0.01;
          EXPECT_TRUE(ekf->Update({z}, {{0, ekf->landmarks()[robot].id, 0.0}}).ok());
        }
      }
    }
    ekf->SelectRobot(1);
    ekf->Predict({0.04, -0.03}, 0.1);  // Leaves robot 1's motion deferred.
  }

  // The sighting of robot b from robot a's sensor as a function of the whole state.
  Eigen::VectorXd Measure(const Eigen::VectorXd& x, int a, int b) const {
    const Pose2 pose = Pose2::FromVector(x.segment<3>(kR * a));
    Eigen::VectorXd z = sensor.Predict(pose, x.segment<2>(kR * b), nullptr, nullptr);
    z(0) += x(kR * a + 6);  // The observer's range bias.
    return z;
  }

  RangeBearingModel sensor;
  std::unique_ptr<EkfSlam> ekf;
};

TEST(TeamEkfTest, ARobotSightingsPredictionHasTheCentralDifferenceJacobian) {
  TwoRobots team;
  for (const auto& [observer, seen] : {std::pair{1, 0}, std::pair{0, 1}}) {
    const int a = observer, b = seen;  // A structured binding cannot be captured (C++17).
    team.ekf->SelectRobot(a);
    const Eigen::VectorXd x = team.ekf->state();
    const Eigen::MatrixXd P = team.ekf->covariance();
    const Eigen::MatrixXd J = testing::NumericJacobian(
        [&](const Eigen::VectorXd& s) { return team.Measure(s, a, b); }, x, {1});
    const LandmarkPrediction predicted = team.ekf->PredictRobotObservation(b);
    EXPECT_LT((predicted.z_hat - team.Measure(x, a, b)).norm(), 1e-12);
    const Eigen::Matrix2d expected = J * P * J.transpose();
    EXPECT_LT((predicted.covariance - expected).norm(), 1e-7 * expected.norm())
        << "robot " << a << " seeing " << b << "\n"
        << predicted.covariance << "\n"
        << expected;
  }
}

TEST(TeamEkfTest, ASightingStraightBehindHasTheCentralDifferenceJacobianAcrossPi) {
  // Robot 1 just behind robot 0's sensor, a little to either side: bearings near +pi and -pi.
  const RangeBearingModel sensor({0.1, 0.0, 0.0});
  for (const double side : {1e-3, -1e-3}) {
    EkfSlam ekf(std::vector<PoseEstimate>{{{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-3},
                                          {{-1.5, side, 0.7}, Eigen::Matrix3d::Identity() * 2e-3}},
                MakeMotionModel({}), MotionNoiseOptions{}, sensor);
    ekf.SelectRobot(0);
    const Eigen::VectorXd x = ekf.state();
    const auto h = [&](const Eigen::VectorXd& s) -> Eigen::VectorXd {
      return sensor.Predict(Pose2::FromVector(s.head<3>()), s.segment<2>(kR), nullptr, nullptr);
    };
    const Eigen::MatrixXd J = testing::NumericJacobian(h, x, {1});
    const LandmarkPrediction predicted = ekf.PredictRobotObservation(1);
    EXPECT_NEAR(std::abs(predicted.z_hat.y()), kPi, 0.01);
    const Eigen::Matrix2d expected = J * ekf.covariance() * J.transpose();
    EXPECT_LT((predicted.covariance - expected).norm(), 1e-7 * expected.norm()) << side;
  }
}

TEST(TeamEkfTest, ARobotSightingIsTheKalmanUpdateOverBothRobotBlocks) {
  TwoRobots team;
  team.ekf->SelectRobot(0);
  const Eigen::VectorXd x = team.ekf->state();
  const Eigen::MatrixXd P = team.ekf->covariance();
  const Eigen::MatrixXd H = testing::NumericJacobian(
      [&](const Eigen::VectorXd& s) { return team.Measure(s, 0, 1); }, x, {1});
  RangeBearing z = Sighting(0.0, 0.0, Eigen::Vector2d(4e-4, 2e-3).asDiagonal());
  const Eigen::VectorXd z_hat = team.Measure(x, 0, 1);
  z.range = z_hat(0) + 0.03;
  z.bearing = z_hat(1) - 0.02;
  ASSERT_TRUE(team.ekf->ObserveRobot(1, z).ok());

  const Eigen::MatrixXd S = H * P * H.transpose() + z.covariance;
  const Eigen::MatrixXd K = P * H.transpose() * S.inverse();
  const Eigen::VectorXd x_expected = x + K * Eigen::Vector2d(0.03, -0.02);
  const Eigen::MatrixXd P_expected = P - K * S * K.transpose();
  EXPECT_LT((team.ekf->state() - x_expected).norm(), 1e-8 * x.norm());
  EXPECT_LT((team.ekf->covariance() - P_expected).norm(), 1e-7 * P.norm());
  // It moved both robots and the map, and left both robots more certain.
  EXPECT_LT(team.ekf->robot_pose(1).covariance.trace(), (P.block<3, 3>(kR, kR).trace()));
  EXPECT_LT(team.ekf->robot_pose(0).covariance.trace(), (P.block<3, 3>(0, 0).trace()));
}

TEST(TeamEkfTest, ARobotCannotSightItselfOrAnUnknownRobot) {
  TwoRobots team;
  team.ekf->SelectRobot(0);
  const Eigen::VectorXd before = team.ekf->state();
  const RangeBearing z = Sighting(1.0, 0.0, Eigen::Matrix2d::Identity() * 1e-3);
  EXPECT_EQ(team.ekf->ObserveRobot(0, z).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team.ekf->ObserveRobot(2, z).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team.ekf->state(), before);
}

// A team whose robot 0 never moves nor sees anything: robot 1 (its block at offset 7, its motion
// deferred past robot 0's block) estimates as a robot alone does (the one-robot filter shares
// the code, so it is the offsets that this checks).
TEST(TeamEkfTest, ARobotBesideAnIdleOneEstimatesAsARobotAlone) {
  const RangeBearingModel sensor({0.1, 0.0, 0.0});
  CalibrationSetup calibration;
  calibration.options.odometry = true;
  calibration.options.range_bias = true;
  const PoseEstimate start{{0.3, -0.2, 0.4}, Eigen::Matrix3d::Identity() * 1e-4};
  EkfSlam single(start, MakeMotionModel({}), MotionNoiseOptions{}, sensor, calibration);
  EkfSlam team(std::vector<PoseEstimate>{{{5.0, 5.0, 1.0}, Eigen::Matrix3d::Identity()}, start},
               MakeMotionModel({}), MotionNoiseOptions{}, sensor, calibration);
  team.SelectRobot(1);
  const Eigen::Matrix2d R = Eigen::Matrix2d::Identity() * 1e-3;
  for (EkfSlam* ekf : {&single, &team}) {
    ekf->Predict({0.1, 0.05}, 0.1);
    const int64_t a = ekf->AddLandmark(Sighting(0.8, 0.3, R));
    const int64_t b = ekf->AddLandmark(Sighting(1.2, -0.4, R));
    for (int k = 0; k < 3; ++k) ekf->Predict({0.1, 0.05}, 0.1);
    ASSERT_TRUE(
        ekf->Update({Sighting(0.72, 0.41, R), Sighting(1.1, -0.35, R)}, {{0, a, 0.0}, {1, b, 0.0}})
            .ok());
    ekf->Predict({0.05, -0.02}, 0.1);  // Left deferred.
  }
  // Robot 1's block and the landmarks, after robot 0's block: the single filter's state.
  const Eigen::VectorXd x = team.state();
  const Eigen::MatrixXd P = team.covariance();
  const int n = static_cast<int>(single.state().size());
  EXPECT_LT((x.tail(n) - single.state()).norm(), 1e-12);
  EXPECT_LT((P.bottomRightCorner(n, n) - single.covariance()).norm(),
            1e-12 * single.covariance().norm());
  // Robot 0 was left as it started, uncorrelated with all of it.
  EXPECT_EQ(team.robot_pose(0).pose.vector(), Eigen::Vector3d(5.0, 5.0, 1.0));
  EXPECT_EQ(P.topRows<kR>().rightCols(n), Eigen::MatrixXd::Zero(kR, n));
}

// Case Study One driven by three robots at once: robots 0 and 1 with lasers (robot 1 starting
// on the far side), robot 2 with no laser, 0.6 m behind robot 0 on its path and sighting it.
struct ThreeRobotRun {
  double error[3] = {0, 0, 0};  // Mean position error over every odometry step, m.
  int landmarks = 0;
  TeamCounts counts;
  std::optional<TeamMerge> merge;
};

// `base` driven from `first`, then its waypoints from `waypoint` on.
Scenario StartingAt(int waypoint, const Eigen::Vector2d& first,
                    const Scenario& base = CaseStudyOne()) {
  Scenario scenario = base;
  std::vector<Eigen::Vector2d> loop;
  loop.push_back(first);
  const auto& w = base.waypoints;
  for (size_t k = 0; k < w.size(); ++k) loop.push_back(w[(waypoint + k) % w.size()]);
  if ((loop[1] - first).norm() < 1e-9) loop.erase(loop.begin());
  scenario.waypoints = loop;
  const Eigen::Vector2d heading = scenario.waypoints[1] - scenario.waypoints[0];
  scenario.initial_pose = {first.x(), first.y(), std::atan2(heading.y(), heading.x())};
  return scenario;
}

enum class Mode { kAlone, kTeam, kTeamWithSightings, kSightingsFromAnUnknownStart };

ThreeRobotRun RunThreeRobots(Mode mode, Algorithm algorithm = Algorithm::kEkf) {
  const Scenario scenarios[3] = {StartingAt(1, {1.1, 0.5}), StartingAt(2, {2.5, 1.5}),
                                 CaseStudyOne()};
  PipelineOptions options = DefaultPipelineOptions(scenarios[0]);
  options.algorithm = algorithm;
  std::vector<Simulator> simulators;
  std::vector<PoseEstimate> starts;
  for (int r = 0; r < 3; ++r) {
    simulators.emplace_back(scenarios[r], SimulatorOptions{}, 11 + r);
    starts.push_back({scenarios[r].initial_pose, Eigen::Matrix3d::Zero()});
  }
  std::unique_ptr<TeamPipeline> team;
  std::vector<std::unique_ptr<SlamPipeline>> alone(3);
  if (mode == Mode::kAlone) {
    for (int r = 0; r < 3; ++r) {
      EXPECT_TRUE(SlamPipeline::Create(options, starts[r], &alone[r]).ok());
    }
  } else {
    TeamOptions team_options;
    if (mode == Mode::kSightingsFromAnUnknownStart) {
      team_options.unknown_starts = {2};  // Robot 2 starts in a frame of its own, at its origin.
      team_options.merge_min_links = 10;  // Blind, it has no map to be found by.
      starts[2] = {};
    }
    EXPECT_TRUE(TeamPipeline::Create(options, starts, &team, team_options).ok());
  }
  auto scan = [&](int r, const LaserScan& s) {
    return team ? team->AddScan(r, s) : alone[r]->AddScan(s);
  };
  auto odometry = [&](int r, const OdometryPose& o) {
    return team ? team->AddOdometry(r, o) : alone[r]->AddOdometry(o);
  };
  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss;
  const RangeBearingModel sensor(options.laser.robot_T_sensor);
  ThreeRobotRun run;
  int64_t steps[3] = {0, 0, 0};
  SimulationStep step[3];
  bool running[3] = {true, true, true};
  while (running[0] || running[1] || running[2]) {
    for (int r = 0; r < 3; ++r) {
      if (!running[r] || !(running[r] = simulators[r].Next(&step[r]))) continue;
      if (step[r].scan && r != 2) {
        EXPECT_TRUE(scan(r, *step[r].scan).ok());
      }
      EXPECT_TRUE(odometry(r, step[r].odometry).ok());
    }
    // Robot 2 sights robot 0 at its laser's rate, from the true poses with the laser's noise.
    if ((mode == Mode::kTeamWithSightings || mode == Mode::kSightingsFromAnUnknownStart) &&
        running[0] && running[2] && step[2].scan) {
      const Eigen::Vector2d z =
          sensor.Predict(step[2].true_pose, step[0].true_pose.translation(), nullptr, nullptr);
      if (z.x() < options.laser.max_range_m && std::abs(z.y()) < 1.5) {
        (void)team->AddRobotSighting({step[2].time, 2, 0,
                                      z.x() + std::sqrt(noise(0, 0)) * gauss(rng),
                                      z.y() + std::sqrt(noise(1, 1)) * gauss(rng)});
      }
    }
    for (int r = 0; r < 3; ++r) {
      if (!running[r] || (team && !team->merged(r))) continue;
      const Pose2 estimate = team ? team->pose(r).pose : alone[r]->pose().pose;
      run.error[r] += (estimate.translation() - step[r].true_pose.translation()).norm();
      ++steps[r];
    }
  }
  for (int r = 0; r < 3; ++r) run.error[r] /= static_cast<double>(steps[r]);
  if (team) {
    team->Finish();
    run.landmarks = static_cast<int>(team->landmarks().size());
    run.counts = team->counts();
    if (!team->merges().empty()) run.merge = team->merges().front();
  }
  return run;
}

void ExpectThreeRobotsShareOneMapAndTheSightedRobotFollowsTheOneItSees(Algorithm algorithm) {
  const ThreeRobotRun alone = RunThreeRobots(Mode::kAlone, algorithm);
  const ThreeRobotRun team = RunThreeRobots(Mode::kTeam, algorithm);
  const ThreeRobotRun sighted = RunThreeRobots(Mode::kTeamWithSightings, algorithm);
  std::printf(
      "mean error (m), robots 0 1 2: alone %.4f %.4f %.4f; one map %.4f %.4f %.4f; "
      "with sightings %.4f %.4f %.4f (%lld applied, %lld gated, %lld out of time); "
      "%d landmarks\n",
      alone.error[0], alone.error[1], alone.error[2], team.error[0], team.error[1], team.error[2],
      sighted.error[0], sighted.error[1], sighted.error[2],
      static_cast<long long>(sighted.counts.applied),
      static_cast<long long>(sighted.counts.rejected_by_gate),
      static_cast<long long>(sighted.counts.out_of_time), sighted.landmarks);
  EXPECT_EQ(team.landmarks, 10);  // One map of the ten posts, not one per robot.
  EXPECT_EQ(sighted.landmarks, 10);
  // The blind robot only dead-reckons alone; sighting robot 0 it is as good as robot 0.
  EXPECT_LT(sighted.error[2], 0.3 * alone.error[2]);
  EXPECT_LT(sighted.error[2], 3 * sighted.error[0] + 0.01);
  for (int r = 0; r < 3; ++r) EXPECT_LT(sighted.error[r], alone.error[r]) << "robot " << r;
  EXPECT_GT(sighted.counts.applied, 0.9 * sighted.counts.robot_sightings);
  EXPECT_EQ(sighted.counts.out_of_time, 0);
}

TEST(TeamPipelineTest, ThreeRobotsShareOneMapAndTheSightedRobotFollowsTheOneItSees) {
  ExpectThreeRobotsShareOneMapAndTheSightedRobotFollowsTheOneItSees(Algorithm::kEkf);
}

// The smoother's team: a keyframe chain per robot in one graph, sightings as factors.
TEST(TeamPipelineTest, ThreeSmootherRobotsShareOneMapAndTheSightedRobotFollowsTheOneItSees) {
  ExpectThreeRobotsShareOneMapAndTheSightedRobotFollowsTheOneItSees(Algorithm::kSmoother);
}

TEST(TeamPipelineTest, ABlindRobotWithAnUnknownStartIsMergedByItsSightingsOfAnother) {
  const ThreeRobotRun sighted = RunThreeRobots(Mode::kTeamWithSightings);
  const ThreeRobotRun unknown = RunThreeRobots(Mode::kSightingsFromAnUnknownStart);
  ASSERT_TRUE(unknown.merge.has_value()) << unknown.counts.frame_links << " links";
  std::printf(
      "robot 2 merged at %.1f s (%s), %lld links; mean error after it %.4f m (known "
      "start %.4f)\n",
      unknown.merge->time, unknown.merge->evidence.c_str(),
      static_cast<long long>(unknown.counts.frame_links), unknown.error[2], sighted.error[2]);
  EXPECT_NE(unknown.merge->evidence.find("sightings"), std::string::npos);
  EXPECT_LT(unknown.merge->time, 20.0);
  EXPECT_LT(unknown.error[2], 2 * sighted.error[2] + 0.005);
}

TEST(TeamPipelineTest, SightingsFromOneRelativePoseCountOnceWithAMinimumMotion) {
  PipelineOptions options;
  options.motion.type = MotionModelType::kVelocity;
  const std::vector<PoseEstimate> starts = {{{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-4},
                                            {{2.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-4}};
  TeamOptions team_options;
  team_options.min_relative_motion_m = 0.1;
  std::unique_ptr<TeamPipeline> team;
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &team, team_options).ok());
  for (int k = 0; k <= 100; ++k) {  // Two robots standing 2 m apart, robot 0 sighting robot 1.
    const double t = 0.1 * k;
    for (int r = 0; r < 2; ++r) ASSERT_TRUE(team->AddControl(r, {t, {0.0, 0.0}}).ok());
    ASSERT_TRUE(team->AddRobotSighting({t, 0, 1, 2.0 + options.laser.robot_T_sensor.x, 0.0}).ok());
  }
  EXPECT_EQ(team->counts().robot_sightings, 101);
  EXPECT_EQ(team->counts().applied, 1);
  EXPECT_EQ(team->counts().repeated, 100);
}

TEST(TeamPipelineTest, NoSightingIsUsedWhileARobotsHeadingIsTooUncertainToLineariseAbout) {
  PipelineOptions options;
  options.motion.type = MotionModelType::kVelocity;
  const std::vector<PoseEstimate> starts = {
      {{0.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()},
      {{2.0, 0.0, 0.0}, Eigen::Vector3d(1e-4, 1e-4, 0.25).asDiagonal()}};  // 0.5 rad.
  TeamOptions team_options;
  team_options.max_heading_sigma_rad = 0.2;
  std::unique_ptr<TeamPipeline> team;
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &team, team_options).ok());
  for (int r = 0; r < 2; ++r) ASSERT_TRUE(team->AddControl(r, {0.0, {0.0, 0.0}}).ok());
  const RobotSighting sighting{0.0, 0, 1, 2.0 + options.laser.robot_T_sensor.x, 0.0};
  ASSERT_TRUE(team->AddRobotSighting(sighting).ok());
  EXPECT_EQ(team->counts().uncertain_heading, 1);
  EXPECT_EQ(team->counts().applied, 0);
  team_options.max_heading_sigma_rad = 0.0;  // No bound: used.
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &team, team_options).ok());
  for (int r = 0; r < 2; ++r) ASSERT_TRUE(team->AddControl(r, {0.0, {0.0, 0.0}}).ok());
  ASSERT_TRUE(team->AddRobotSighting(sighting).ok());
  EXPECT_EQ(team->counts().applied, 1);
}

// Two robots on one world, robot 1's start unknown to the team: it maps alone from the origin
// of a frame of its own until its map is found in robot 0's.
struct UnknownStartRun {
  bool merged = false;
  TeamMerge merge;
  double final_error_m = 0.0;  // Robot 1, in the team's frame.
  TeamCounts counts;
  int landmarks = 0;
  std::string refusal;
};

UnknownStartRun RunUnknownStart(const Scenario& first, const Scenario& second,
                                bool merge_own_map = false) {
  const PipelineOptions options = DefaultPipelineOptions(first);
  TeamOptions team_options;
  team_options.unknown_starts = {1};
  team_options.merge_own_map = merge_own_map;
  std::unique_ptr<TeamPipeline> team;
  EXPECT_TRUE(TeamPipeline::Create(options,
                                   {{first.initial_pose, Eigen::Matrix3d::Zero()}, PoseEstimate{}},
                                   &team, team_options)
                  .ok());
  Simulator simulators[2] = {{first, SimulatorOptions{}, 21}, {second, SimulatorOptions{}, 22}};
  SimulationStep step[2];
  bool running[2] = {true, true};
  UnknownStartRun run;
  while (running[0] || running[1]) {
    for (int r = 0; r < 2; ++r) {
      if (!running[r] || !(running[r] = simulators[r].Next(&step[r]))) continue;
      if (step[r].scan) {
        EXPECT_TRUE(team->AddScan(r, *step[r].scan).ok());
      }
      EXPECT_TRUE(team->AddOdometry(r, step[r].odometry).ok());
      if (r == 1 && team->merged(1)) {
        run.final_error_m =
            (team->pose(1).pose.translation() - step[1].true_pose.translation()).norm();
      }
    }
  }
  team->Finish();
  run.merged = team->merged(1);
  if (!team->merges().empty()) run.merge = team->merges().front();
  run.counts = team->counts();
  run.landmarks = static_cast<int>(team->landmarks().size());
  run.refusal = team->last_merge_refusal();
  return run;
}

TEST(TeamPipelineTest, ARobotWithAnUnknownStartIsMergedWhereItsMapFitsTheTeams) {
  // Not Case Study One: half a turn about its centre puts 8 of its 10 posts within 0.1 m of
  // others, so a partial map of it fits two ways (and is refused).
  const Scenario first = FourByFourLoop();
  const Scenario second = StartingAt(2, {3.4, 3.4}, first);  // The far corner, heading back.
  const UnknownStartRun run = RunUnknownStart(first, second);
  ASSERT_TRUE(run.merged) << run.counts.merge_searches << " searches, " << run.counts.merges_refused
                          << " refused (" << run.refusal << "), " << run.counts.merges_too_uncertain
                          << " too uncertain";
  std::printf(
      "merged at %.1f s (%s): its frame %.3f m, %.2f deg from its true start; final "
      "error %.4f m; %d landmarks\n",
      run.merge.time, run.merge.evidence.c_str(),
      (run.merge.team_T_own.translation() - second.initial_pose.translation()).norm(),
      std::abs(WrapAngle(run.merge.team_T_own.theta - second.initial_pose.theta)) * 180 / kPi,
      run.final_error_m, run.landmarks);
  EXPECT_NE(run.merge.evidence.find("constellation"), std::string::npos) << run.merge.evidence;
  EXPECT_LT((run.merge.team_T_own.translation() - second.initial_pose.translation()).norm(), 0.1);
  EXPECT_LT(std::abs(WrapAngle(run.merge.team_T_own.theta - second.initial_pose.theta)), 0.035);
  EXPECT_LT(run.final_error_m, 0.05);
  EXPECT_EQ(run.landmarks, 10);
}

TEST(TeamPipelineTest, ARobotsOwnMapJoinsTheTeamsWithItsLandmarksFused) {
  const Scenario first = FourByFourLoop();
  const Scenario second = StartingAt(2, {3.4, 3.4}, first);
  const UnknownStartRun run = RunUnknownStart(first, second, /*merge_own_map=*/true);
  ASSERT_TRUE(run.merged) << run.counts.merge_searches << " searches, " << run.counts.merges_refused
                          << " refused (" << run.refusal << ")";
  std::printf("own map fused at %.1f s (%s): final error %.4f m, %d landmarks\n", run.merge.time,
              run.merge.evidence.c_str(), run.final_error_m, run.landmarks);
  EXPECT_LT((run.merge.team_T_own.translation() - second.initial_pose.translation()).norm(), 0.1);
  EXPECT_LT(run.final_error_m, 0.05);
  EXPECT_EQ(run.landmarks, 10);  // Every shared post fused, not mapped twice.
}

// The 4 x 4 loop with robot 1's start unknown, saved at `save_at` steps and loaded into a new
// team: both go on alike to the end, bit for bit.
void ExpectASavedTeamGoesOnAsTheOriginal(int save_at, bool merged_when_saved) {
  const Scenario first = FourByFourLoop();
  const Scenario second = StartingAt(2, {3.4, 3.4}, first);
  const PipelineOptions options = DefaultPipelineOptions(first);
  TeamOptions team_options;
  team_options.unknown_starts = {1};
  const std::vector<PoseEstimate> starts = {{first.initial_pose, Eigen::Matrix3d::Zero()}, {}};
  std::unique_ptr<TeamPipeline> team, restored;
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &team, team_options).ok());
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &restored, team_options).ok());
  Simulator simulators[2] = {{first, SimulatorOptions{}, 21}, {second, SimulatorOptions{}, 22}};
  SimulationStep step;
  for (int k = 0; k < 12000; ++k) {
    if (k == save_at) {
      EXPECT_EQ(team->merged(1), merged_when_saved);
      StateWriter out;
      ASSERT_TRUE(team->SaveState(&out));
      const std::string bytes = out.Take();
      StateReader in(bytes);
      in.set_layout(kStateLayout);
      ASSERT_TRUE(restored->LoadState(&in).ok());
    }
    for (int r = 0; r < 2; ++r) {
      if (!simulators[r].Next(&step)) continue;
      for (TeamPipeline* t : {team.get(), restored.get()}) {
        if (k < save_at && t == restored.get()) continue;
        if (step.scan) {
          ASSERT_TRUE(t->AddScan(r, *step.scan).ok());
        }
        ASSERT_TRUE(t->AddOdometry(r, step.odometry).ok());
      }
    }
  }
  ASSERT_TRUE(team->merged(1));
  EXPECT_TRUE(restored->merged(1));
  EXPECT_EQ(team->ekf()->state(), restored->ekf()->state());
  EXPECT_EQ(team->ekf()->covariance(), restored->ekf()->covariance());
  EXPECT_EQ(team->merges().size(), restored->merges().size());
  EXPECT_EQ(team->counts().merge_searches, restored->counts().merge_searches);
}

TEST(TeamPipelineTest, ATeamSavedBeforeARobotMergesGoesOnBitForBit) {
  ExpectASavedTeamGoesOnAsTheOriginal(/*save_at=*/2000, /*merged_when_saved=*/false);  // 20 s.
}

TEST(TeamPipelineTest, ATeamSavedAfterARobotMergedGoesOnBitForBit) {
  ExpectASavedTeamGoesOnAsTheOriginal(/*save_at=*/6000, /*merged_when_saved=*/true);  // 60 s.
}

// Two robots on Case Study One's loop, robot 1 switched on 20 s after robot 0: named at the
// team's creation (and silent until then), or joining then (AddRobot). With `saved`, the
// joined team is saved at 30 s and goes on from a team created alike (joined before the load).
void ExpectAJoiningRobotEstimatesAsOneNamedAtCreation(bool saved) {
  const std::vector<Scenario> scenarios = SpreadAlongTheLoop(CaseStudyOne(), 2);
  const PipelineOptions options = DefaultPipelineOptions(scenarios[0]);
  std::vector<PoseEstimate> starts;
  for (const Scenario& scenario : scenarios) {
    starts.push_back({scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8});
  }
  std::unique_ptr<TeamPipeline> named, joined;
  TeamOptions room;
  room.max_robots = 2;
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &named).ok());
  ASSERT_TRUE(TeamPipeline::Create(options, {starts[0]}, &joined, room).ok());
  Simulator simulators[2] = {{scenarios[0], {}, 5}, {scenarios[1], {}, 6}};
  constexpr double kJoinS = 20.0, kSaveS = 30.0;
  SimulationStep step;
  bool saved_yet = false;
  for (int tick = 0; simulators[0].Next(&step) && tick < 8000; ++tick) {
    const bool on = step.time >= kJoinS;
    if (on && joined->robot_count() == 1) {
      int r = -1;
      ASSERT_TRUE(joined->AddRobot(starts[1], /*unknown_start=*/false, &r).ok());
      ASSERT_EQ(r, 1);
    }
    for (TeamPipeline* team : {named.get(), joined.get()}) {
      if (step.scan) {
        ASSERT_TRUE(team->AddScan(0, *step.scan).ok());
      }
      ASSERT_TRUE(team->AddOdometry(0, step.odometry).ok());
    }
    if (on) {
      SimulationStep other;
      ASSERT_TRUE(simulators[1].Next(&other));
      for (TeamPipeline* team : {named.get(), joined.get()}) {
        if (other.scan) {
          ASSERT_TRUE(team->AddScan(1, *other.scan).ok());
        }
        ASSERT_TRUE(team->AddOdometry(1, other.odometry).ok());
      }
    }
    if (saved && !saved_yet && step.time >= kSaveS) {
      saved_yet = true;
      StateWriter out;
      ASSERT_TRUE(joined->SaveState(&out));
      const std::string bytes = out.Take();
      std::unique_ptr<TeamPipeline> restored;
      ASSERT_TRUE(TeamPipeline::Create(options, {starts[0]}, &restored, room).ok());
      int r = -1;
      ASSERT_TRUE(restored->AddRobot(starts[1], false, &r).ok());
      StateReader in(bytes);
      ASSERT_TRUE(restored->LoadState(&in).ok());
      joined = std::move(restored);
    }
  }
  ASSERT_EQ(joined->robot_count(), 2);
  EXPECT_EQ(joined->landmarks().size(), 10u);
  const Eigen::VectorXd& a = named->ekf()->state();
  const Eigen::VectorXd& b = joined->ekf()->state();
  ASSERT_EQ(a.size(), b.size());
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-9);
  const Eigen::MatrixXd pa = named->ekf()->covariance(), pb = joined->ekf()->covariance();
  EXPECT_LT((pa - pb).cwiseAbs().maxCoeff(), 1e-12);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(named->robot(r).counts().corrections, joined->robot(r).counts().corrections);
  }
}

TEST(TeamPipelineTest, ARobotJoiningLaterEstimatesAsOneNamedAtCreation) {
  ExpectAJoiningRobotEstimatesAsOneNamedAtCreation(/*saved=*/false);
}

TEST(TeamPipelineTest, ATeamSavedAfterARobotJoinedGoesOnAsOneNamedAtCreation) {
  ExpectAJoiningRobotEstimatesAsOneNamedAtCreation(/*saved=*/true);
}

TEST(TeamPipelineTest, AJoinPastTheTeamsRoomOrFromAnInvalidStartIsRefused) {
  const PipelineOptions options = DefaultPipelineOptions(CaseStudyOne());
  std::unique_ptr<TeamPipeline> team;
  ASSERT_TRUE(TeamPipeline::Create(options, {PoseEstimate{}}, &team).ok());
  int r = -1;
  EXPECT_EQ(team->AddRobot({}, false, &r).code(), StatusCode::kResourceExhausted)
      << "made for the robots it was created with";
  TeamOptions room;
  room.max_robots = TeamPipeline::kMaxRobots + 1;
  EXPECT_EQ(TeamPipeline::Create(options, {PoseEstimate{}}, &team, room).code(),
            StatusCode::kInvalidArgument);
  room.max_robots = TeamPipeline::kMaxRobots;
  ASSERT_TRUE(TeamPipeline::Create(options, {PoseEstimate{}}, &team, room).ok());
  PoseEstimate bad;
  bad.pose.x = std::nan("");
  EXPECT_EQ(team->AddRobot(bad, false, &r).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team->robot_count(), 1);
  for (int k = 1; k < TeamPipeline::kMaxRobots; ++k) {
    ASSERT_TRUE(
        team->AddRobot({{0.1 * k, 0.0, 0.0}, Eigen::Matrix3d::Zero()}, k % 2 == 0, &r).ok());
    EXPECT_EQ(r, k);
  }
  EXPECT_EQ(team->AddRobot({}, false, &r).code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(team->robot_count(), TeamPipeline::kMaxRobots);
  EXPECT_FALSE(team->merged(2));
  EXPECT_TRUE(team->merged(3));
}

TEST(TeamPipelineTest, AMapThatFitsTheTeamsTwoWaysIsNeverMerged) {
  // Fifteen posts on a 5 x 3 grid: turned by half a turn about its centre it is the same map,
  // so any match has a twin as good.
  Scenario grid = CaseStudyOne();
  grid.world.cylinders.clear();
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 3; ++j)
      grid.world.cylinders.push_back({{0.3 + 0.6 * i, 0.2 + 0.8 * j}, 0.05});
  }
  grid.waypoints = {{0.3, 0.6}, {2.7, 0.6}, {2.7, 1.4}, {0.3, 1.4}};
  grid.initial_pose = {0.3, 0.6, 0.0};
  grid.laps = 3;
  Scenario second = grid;
  second.waypoints = {{2.7, 1.4}, {0.3, 1.4}, {0.3, 0.6}, {2.7, 0.6}};
  second.initial_pose = {2.7, 1.4, kPi};
  const UnknownStartRun run = RunUnknownStart(grid, second);
  std::printf(
      "%lld searches, %lld refused (%s); merged: %d at %.1f s, %s, frame %.3f m %.2f rad "
      "from the true start\n",
      static_cast<long long>(run.counts.merge_searches),
      static_cast<long long>(run.counts.merges_refused), run.refusal.c_str(), run.merged,
      run.merge.time, run.merge.evidence.c_str(),
      (run.merge.team_T_own.translation() - second.initial_pose.translation()).norm(),
      WrapAngle(run.merge.team_T_own.theta - second.initial_pose.theta));
  EXPECT_FALSE(run.merged);
  EXPECT_GT(run.counts.merges_refused, 0);
}

// Two robots on Case Study One, robot 1's laser mounted 0.25 m ahead (robot 0's: 0.1 m): the
// mean position error of robot 1 with its own options, or with the team's.
double SecondRobotErrorWithItsMount(bool own_options) {
  const Scenario first = StartingAt(1, {1.1, 0.5});
  Scenario second = StartingAt(2, {2.5, 1.5});
  second.laser.robot_T_sensor = {0.25, 0.0, 0.0};
  TeamOptions team_options;
  if (own_options) {
    team_options.robot_options = {DefaultPipelineOptions(first), DefaultPipelineOptions(second)};
  }
  std::unique_ptr<TeamPipeline> team;
  EXPECT_TRUE(TeamPipeline::Create(DefaultPipelineOptions(first),
                                   {{first.initial_pose, Eigen::Matrix3d::Zero()},
                                    {second.initial_pose, Eigen::Matrix3d::Zero()}},
                                   &team, team_options)
                  .ok());
  Simulator simulators[2] = {{first, SimulatorOptions{}, 31}, {second, SimulatorOptions{}, 32}};
  SimulationStep step;
  double error = 0.0;
  int steps = 0;
  for (bool running = true; running;) {
    running = false;
    for (int r = 0; r < 2; ++r) {
      if (!simulators[r].Next(&step)) continue;
      running = true;
      if (step.scan) (void)team->AddScan(r, *step.scan);
      (void)team->AddOdometry(r, step.odometry);
      if (r == 1) {
        error += (team->pose(1).pose.translation() - step.true_pose.translation()).norm();
        ++steps;
      }
    }
  }
  return error / steps;
}

TEST(TeamPipelineTest, EachRobotMayHaveItsOwnLaserMount) {
  const double own = SecondRobotErrorWithItsMount(true);
  const double shared = SecondRobotErrorWithItsMount(false);
  std::printf(
      "robot 1, laser 0.25 m ahead: mean error %.4f m with its own mount, %.4f m taken "
      "for the team's 0.1 m\n",
      own, shared);
  EXPECT_LT(own, 0.02);
  EXPECT_LT(own, 0.5 * shared);
}

TEST(TeamPipelineTest, OnlyTheEkfAndTheSmootherTakeATeam) {
  PipelineOptions options;
  std::unique_ptr<TeamPipeline> team;
  const std::vector<PoseEstimate> starts(2);
  for (const Algorithm algorithm : {Algorithm::kMpf, Algorithm::kFastSlam2}) {
    options.algorithm = algorithm;
    const Status status = TeamPipeline::Create(options, starts, &team);
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(status.message().find("EKF or the smoother only"), std::string::npos)
        << status.message();
  }
  options.algorithm = Algorithm::kSmoother;
  TeamOptions room;
  room.max_robots = 3;
  ASSERT_TRUE(TeamPipeline::Create(options, starts, &team, room).ok());
  int joined = -1;
  const Status unknown = team->AddRobot(PoseEstimate{}, /*unknown_start=*/true, &joined);
  EXPECT_EQ(unknown.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.message().find("needs every robot's start"), std::string::npos)
      << unknown.message();
  TeamOptions unknown_starts;
  unknown_starts.unknown_starts = {1};
  EXPECT_EQ(TeamPipeline::Create(options, starts, &team, unknown_starts).code(),
            StatusCode::kInvalidArgument);
  options.algorithm = Algorithm::kEkf;
  EXPECT_EQ(TeamPipeline::Create(options, {}, &team).code(), StatusCode::kInvalidArgument);
  TeamOptions bad;
  bad.merge_min_links = -1;
  EXPECT_EQ(TeamPipeline::Create(options, starts, &team, bad).code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.robot_options = {options};  // One of two.
  EXPECT_EQ(TeamPipeline::Create(options, starts, &team, bad).code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.unknown_starts = {0};  // Robot 0's start is the team's frame.
  EXPECT_EQ(TeamPipeline::Create(options, starts, &team, bad).code(), StatusCode::kInvalidArgument);
  PipelineOptions compressed = options;
  compressed.ekf.compressed.enabled = true;
  const Status one_robot = TeamPipeline::Create(compressed, starts, &team);
  EXPECT_NE(one_robot.message().find("ekf.compressed estimates one robot"), std::string::npos)
      << one_robot.message();
  EXPECT_TRUE(TeamPipeline::Create(options, starts, &team).ok());
  EXPECT_EQ(team->AddRobotSighting({0.0, 0, 0, 1.0, 0.0}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team->AddControl(2, {0.0, {0.0, 0.0}}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team->AddControl(-1, {0.0, {0.0, 0.0}}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team->AddRobotSighting({0.0, 0, 1, -1.0, 0.0}).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rsp::core
