#include "core/smoother/smoother_slam.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>

#include "core/common/angle.h"
#include "core/filter/ekf_slam.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::core {
namespace {

RangeBearing Observation(const Eigen::Vector2d& z, int64_t known_id = kNoKnownId,
                         double sigma_range = 0.02, double sigma_bearing = 0.01) {
  RangeBearing observation;
  observation.range = z.x();
  observation.bearing = z.y();
  observation.known_id = known_id;
  observation.covariance =
      Eigen::Vector2d(sigma_range * sigma_range, sigma_bearing * sigma_bearing).asDiagonal();
  return observation;
}

const PoseEstimate kStart{{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-8};

// A closed form: seen only from one (known) pose, a landmark's least-squares position is where
// the mean of its sightings points.
TEST(SmootherSlamTest, LandmarkSeenFromOnePoseSitsAtTheMeanSighting) {
  const RangeBearingModel sensor({0.1, 0.0, 0.0});
  SmootherOptions options;
  options.loss = RobustLoss::kNone;  // Plain least squares: the mean is its minimum.
  const PoseEstimate known{kStart.pose, Eigen::Matrix3d::Zero()};  // Held fixed.
  SmootherSlam smoother(known, std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor,
                        options, 5.0);
  const std::vector<Eigen::Vector2d> sightings{{3.0, 0.20}, {3.1, 0.22}, {2.95, 0.18}, {3.05, 0.2}};
  const int64_t id = smoother.AddLandmark(Observation(sightings[0]));
  std::vector<RangeBearing> observations;
  std::vector<Match> matches;
  for (size_t k = 1; k < sightings.size(); ++k) {
    matches.push_back({static_cast<int>(observations.size()), id, 0.0});
    observations.push_back(Observation(sightings[k]));
  }
  ASSERT_TRUE(smoother.Update(observations, matches).ok());
  smoother.Finish();  // Solved to convergence.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& z : sightings) mean += z / static_cast<double>(sightings.size());
  const Eigen::Vector2d expected = sensor.Invert(kStart.pose, mean, nullptr, nullptr);
  // Ceres stops at a relative cost change of 1e-6: within 1e-5 m (5e-4 sigma).
  EXPECT_LT((smoother.landmark(id)->position - expected).norm(), 1e-5);
}

// With nothing seen, the smoother is dead reckoning: the same pose and covariance as the EKF's
// prediction (the same motion model and noise).
TEST(SmootherSlamTest, OdometryAlonePredictsLikeTheEkf) {
  const RangeBearingModel sensor({0.0, 0.0, 0.0});
  const auto model = std::make_shared<OdometryModel>();
  SmootherSlam smoother(kStart, model, MotionNoiseOptions{}, sensor, SmootherOptions{}, 5.0);
  EkfSlam ekf(kStart, model, MotionNoiseOptions{}, sensor);
  for (int k = 0; k < 50; ++k) {
    const Increment step{0.05, 0.02 * std::sin(k * 0.3)};
    smoother.Predict(step, 0.1);
    ekf.Predict(step, 0.1);
  }
  EXPECT_LT((smoother.pose().pose.vector() - ekf.pose().pose.vector()).norm(), 1e-12);
  EXPECT_LT((smoother.pose().covariance - ekf.pose().covariance).norm(), 1e-9);
}

// A blind stretch is a chain of keyframes options.keyframe_interval_s apart, each where dead
// reckoning puts it: the trajectory keeps the stretch's curve (not one chord across it).
TEST(SmootherSlamTest, ABlindStretchGetsAKeyframeEveryInterval) {
  const RangeBearingModel sensor({0.0, 0.0, 0.0});
  const auto model = std::make_shared<OdometryModel>();
  SmootherOptions options;
  options.keyframe_interval_s = 1.0;
  SmootherSlam smoother(kStart, model, MotionNoiseOptions{}, sensor, options, 5.0);
  EkfSlam ekf(kStart, model, MotionNoiseOptions{}, sensor);
  smoother.SetTime(0.0);
  std::vector<Pose2> dead_reckoned;
  for (int k = 1; k <= 100; ++k) {  // 10 s on a circle of radius 2 m: 0.05 m and 0.025 rad a step.
    smoother.Predict({0.05, 0.025}, 0.1);
    ekf.Predict({0.05, 0.025}, 0.1);
    if (k % 10 == 0) dead_reckoned.push_back(ekf.pose().pose);
  }
  const PoseGraph& graph = smoother.graph();
  ASSERT_EQ(graph.poses.size(), 11u);
  for (size_t k = 1; k < graph.poses.size(); ++k) {
    EXPECT_NEAR(graph.poses[k].time, static_cast<double>(k), 1e-9);
    EXPECT_LT((graph.poses[k].x - dead_reckoned[k - 1].vector()).norm(), 1e-9) << k;
  }
  EXPECT_LT((smoother.pose().pose.vector() - ekf.pose().pose.vector()).norm(), 1e-9);
  EXPECT_LT((smoother.pose().covariance - ekf.pose().covariance).norm(), 1e-9);
}

// A small world driven in a loop with a turn bias: the estimate drifts; when the first
// landmarks come back into view the full optimization pulls the whole loop in.
class LoopWorld {
 public:
  LoopWorld() {
    for (int k = 0; k < 24; ++k) {
      const double a = 2.0 * kPi * k / 24.0;
      const double radius = k % 2 ? 12.5 : 7.5;
      landmarks_.emplace_back(radius * std::cos(a), radius * std::sin(a) + 10.0);
    }
  }

  // Drives `laps` of a circle of radius 10 about (0, 10), a scan every 0.1 s, and returns the
  // largest position error along the way before and after `mark`'s scan.
  struct Errors {
    double before_closure = 0.0;
    double final_start = 0.0;  // The first keyframe's error after Finish.
    double final_max = 0.0;    // The largest keyframe error after Finish.
  };

  Errors Drive(SmootherSlam* smoother, int scans, uint64_t seed = 7) const {
    std::mt19937_64 random(seed);
    std::normal_distribution<double> unit;
    const RangeBearingModel sensor({0.0, 0.0, 0.0});
    Pose2 truth{0.0, 0.0, 0.0};
    const double speed = 1.0, turn = 0.1;  // A 10 m circle in 63 s.
    std::vector<Pose2> truths{truth};
    Errors errors;
    double time = 0.0;
    for (int scan = 0; scan < scans; ++scan) {
      for (int tick = 0; tick < 5; ++tick) {  // Odometry at 50 Hz, turning 8 % too little.
        const Increment step{speed * 0.02, turn * 0.02};
        truth = ApplyArc(truth, step).pose;
        smoother->Predict({step.distance * (1.0 + 0.01 * unit(random)), step.dtheta * 0.92}, 0.02);
        time += 0.02;
      }
      smoother->SetTime(time);
      std::vector<RangeBearing> observations;
      std::vector<Match> matches;
      std::vector<RangeBearing> fresh;
      for (size_t j = 0; j < landmarks_.size(); ++j) {
        const Eigen::Vector2d z = sensor.Predict(truth, landmarks_[j], nullptr, nullptr);
        if (z.x() > 6.0 || std::abs(z.y()) > kPi / 2) continue;
        const RangeBearing seen = Observation(
            {z.x() + 0.02 * unit(random), z.y() + 0.01 * unit(random)}, static_cast<int64_t>(j));
        if (const auto id = smoother->FindByKnownId(static_cast<int64_t>(j))) {
          matches.push_back({static_cast<int>(observations.size()), *id, 0.0});
          observations.push_back(seen);
        } else {
          fresh.push_back(seen);
        }
      }
      EXPECT_TRUE(smoother->Update(observations, matches).ok());
      for (const RangeBearing& z : fresh) smoother->AddLandmark(z);
      if (scan < 600) {
        errors.before_closure =
            std::max(errors.before_closure,
                     (smoother->pose().pose.translation() - truth.translation()).norm());
      }
      truths.push_back(truth);
    }
    smoother->Finish();
    const PoseGraph& graph = smoother->graph();
    // Keyframe k + 1 was taken at scan k (keyframe 0 is the start).
    errors.final_start = (graph.poses[1].x.head<2>() - truths[1].translation()).norm();
    for (size_t k = 1; k < graph.poses.size() && k < truths.size(); ++k) {
      errors.final_max =
          std::max(errors.final_max, (graph.poses[k].x.head<2>() - truths[k].translation()).norm());
    }
    return errors;
  }

 private:
  std::vector<Eigen::Vector2d> landmarks_;
};

SmootherSlam MakeLoopSmoother(const SmootherOptions& options = {}) {
  MotionNoiseOptions noise;
  noise.dtheta_var_per_m = 4e-3;  // Enough to cover the 8 % turn bias.
  return SmootherSlam(kStart, std::make_shared<OdometryModel>(), noise,
                      RangeBearingModel({0.0, 0.0, 0.0}), options, 5.0);
}

TEST(SmootherSlamTest, LoopClosureCorrectsTheDrift) {
  SmootherSlam smoother = MakeLoopSmoother();
  const LoopWorld::Errors errors = LoopWorld().Drive(&smoother, 700);  // 1.1 laps.
  EXPECT_GE(smoother.full_optimizations(), 2);
  // Stated bound: after the closure every keyframe is within 0.25 m; before it the drift had
  // reached several times that.
  EXPECT_LT(errors.final_max, 0.25);
  EXPECT_GT(errors.before_closure, 2.0 * errors.final_max);
  EXPECT_LT(errors.final_start, 0.1);
}

TEST(SmootherSlamTest, SameInputSameOutput) {
  SmootherOptions options;
  options.full_every_poses = 60;  // Several background optimizations merged along the way.
  SmootherSlam a = MakeLoopSmoother(options);
  SmootherSlam b = MakeLoopSmoother(options);
  LoopWorld().Drive(&a, 250);
  LoopWorld().Drive(&b, 250);
  ASSERT_EQ(a.graph().poses.size(), b.graph().poses.size());
  for (size_t k = 0; k < a.graph().poses.size(); ++k) {
    ASSERT_EQ(a.graph().poses[k].x, b.graph().poses[k].x) << "keyframe " << k;
  }
  EXPECT_EQ(a.landmarks().size(), b.landmarks().size());
}

TEST(SmootherSlamTest, ReportsRevisionsOfThePast) {
  SmootherSlam smoother = MakeLoopSmoother();
  LoopWorld().Drive(&smoother, 40);
  const std::optional<TrajectoryRevision> revision = smoother.TakeTrajectoryRevision();
  ASSERT_TRUE(revision.has_value());
  // Finish revised every keyframe, from the first.
  EXPECT_EQ(revision->poses.size(), smoother.graph().poses.size());
  EXPECT_EQ(revision->from_time, smoother.graph().poses[0].time);
  EXPECT_FALSE(smoother.TakeTrajectoryRevision().has_value());
}

TEST(SmootherSlamTest, SnapshotMidRunGoesOnBitForBit) {
  SmootherOptions options;
  options.full_every_poses = 30;
  options.merge_after_poses = 25;  // A background optimization in flight at the snapshot.
  const RangeBearingModel sensor({0.0, 0.0, 0.0});
  SmootherSlam original = MakeLoopSmoother(options);
  // Drive part of the way by hand so the snapshot lands mid-run.
  std::mt19937_64 random(3);
  std::normal_distribution<double> unit;
  const std::vector<Eigen::Vector2d> landmarks{{2, 1}, {4, -1}, {6, 1.5}, {8, -0.5}, {10, 1}};
  auto step = [&](SmootherSlam* smoother, int k, double noise) {
    smoother->Predict({0.1 + noise, 0.0}, 0.1);
    smoother->SetTime(0.1 * (k + 1));
    const Pose2 truth{0.1 * (k + 1), 0.0, 0.0};
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t j = 0; j < landmarks.size(); ++j) {
      const Eigen::Vector2d z = sensor.Predict(truth, landmarks[j], nullptr, nullptr);
      if (z.x() > 4.0) continue;
      const auto id = smoother->FindByKnownId(static_cast<int64_t>(j));
      if (!id) {
        smoother->AddLandmark(Observation(z, static_cast<int64_t>(j)));
        continue;
      }
      matches.push_back({static_cast<int>(observations.size()), *id, 0.0});
      observations.push_back(Observation(z, static_cast<int64_t>(j)));
    }
    ASSERT_TRUE(smoother->Update(observations, matches).ok());
  };
  std::vector<double> noises;
  for (int k = 0; k < 90; ++k) noises.push_back(0.01 * unit(random));
  for (int k = 0; k < 45; ++k) step(&original, k, noises[k]);
  StateWriter out;
  ASSERT_TRUE(original.SaveState(&out));
  const std::string bytes = out.Take();
  SmootherSlam restored = MakeLoopSmoother(options);
  StateReader in(bytes);
  ASSERT_TRUE(restored.LoadState(&in).ok());
  EXPECT_TRUE(in.done());
  for (int k = 45; k < 90; ++k) {
    step(&original, k, noises[k]);
    step(&restored, k, noises[k]);
  }
  original.Finish();
  restored.Finish();
  ASSERT_EQ(original.graph().poses.size(), restored.graph().poses.size());
  for (size_t k = 0; k < original.graph().poses.size(); ++k) {
    ASSERT_EQ(original.graph().poses[k].x, restored.graph().poses[k].x) << "keyframe " << k;
  }
  EXPECT_EQ(original.pose().pose.vector(), restored.pose().pose.vector());
}

TEST(SmootherSlamTest, TruncatedSnapshotIsDataLoss) {
  SmootherSlam smoother = MakeLoopSmoother();
  LoopWorld().Drive(&smoother, 20);
  StateWriter out;
  ASSERT_TRUE(smoother.SaveState(&out));
  const std::string bytes = out.bytes().substr(0, out.bytes().size() / 2);
  SmootherSlam other = MakeLoopSmoother();
  StateReader in(bytes);
  EXPECT_EQ(other.LoadState(&in).code(), StatusCode::kDataLoss);
}

TEST(SmootherSlamTest, RejectsMatchesOfUnmappedLandmarks) {
  SmootherSlam smoother = MakeLoopSmoother();
  const std::vector<RangeBearing> observations{Observation({2.0, 0.1})};
  EXPECT_EQ(smoother.Update(observations, {{0, 42, 0.0}}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(smoother.graph().poses.size(), 1u);
}

// A post seen again and mapped a second time (the revisit not recognised), then merged: its
// factors re-pointed, the merge tested on a fully optimized copy and taken; after both finish,
// the smoother that associated right from the start has the same factors, so the same
// trajectory and map to Ceres' convergence from other starting values: within 1 mm (the poses'
// sigmas are centimetres; 0.2 mm seen), as the EKF's exact merge.
TEST(SmootherSlamMergeTest, AMergeEqualsTheSmootherThatAssociatedRightFromTheStart) {
  const RangeBearingModel sensor({0.1, 0.0, 0.0});
  const auto model = std::make_shared<OdometryModel>();
  const PoseEstimate start{kStart.pose, Eigen::Matrix3d::Identity() * 1e-4};
  SmootherSlam wrong(start, model, MotionNoiseOptions{}, sensor, SmootherOptions{}, 5.0);
  SmootherSlam right(start, model, MotionNoiseOptions{}, sensor, SmootherOptions{}, 5.0);
  const Eigen::Vector2d post(1.5, 0.4), beacon(0.8, -1.2);
  Pose2 truth;
  std::mt19937 noise(3);
  std::normal_distribution<double> unit;
  auto seen_from = [&](const Pose2& pose) {
    std::vector<RangeBearing> seen;
    for (const Eigen::Vector2d& l : {post, beacon}) {
      const Eigen::Vector2d z = sensor.Predict(pose, l, nullptr, nullptr);
      seen.push_back(Observation(z + Eigen::Vector2d(0.01 * unit(noise), 0.005 * unit(noise))));
    }
    return seen;
  };
  const std::vector<RangeBearing> first = seen_from(truth);
  const int64_t post_id = wrong.AddLandmark(first[0]), beacon_id = wrong.AddLandmark(first[1]);
  ASSERT_EQ(right.AddLandmark(first[0]), post_id);
  ASSERT_EQ(right.AddLandmark(first[1]), beacon_id);
  std::optional<int64_t> twin;
  for (int k = 1; k <= 30; ++k) {
    const Increment step{0.05, 0.02};
    truth = ApplyEuler(truth, step).pose;
    const Increment measured{step.distance * (1 + 0.02 * unit(noise)),
                             step.dtheta + 0.002 * unit(noise)};
    wrong.Predict(measured, 0.1);
    right.Predict(measured, 0.1);
    const std::vector<RangeBearing> seen = seen_from(truth);
    if (k == 15) twin = wrong.AddLandmark(seen[0]);
    const std::vector<Match> matches =
        k == 15 ? std::vector<Match>{{1, beacon_id, 0.0}}
                : std::vector<Match>{{0, twin.value_or(post_id), 0.0}, {1, beacon_id, 0.0}};
    ASSERT_TRUE(wrong.Update(seen, matches).ok());
    ASSERT_TRUE(right.Update(seen, {{0, post_id, 0.0}, {1, beacon_id, 0.0}}).ok());
  }
  ASSERT_EQ(wrong.landmark_count(), 3);
  const Status merged = wrong.MergeLandmarks(post_id, *twin);
  ASSERT_TRUE(merged.ok()) << merged.message();
  EXPECT_EQ(wrong.landmark_count(), 2);
  EXPECT_FALSE(wrong.landmark(*twin));
  wrong.Finish();
  right.Finish();
  EXPECT_EQ(wrong.landmark(post_id)->sightings, right.landmark(post_id)->sightings);
  for (const int64_t id : {post_id, beacon_id}) {
    EXPECT_LT((wrong.landmark(id)->position - right.landmark(id)->position).norm(), 1e-3) << id;
  }
  ASSERT_EQ(wrong.graph().poses.size(), right.graph().poses.size());
  for (size_t k = 0; k < right.graph().poses.size(); ++k) {
    EXPECT_LT((wrong.graph().poses[k].x - right.graph().poses[k].x).norm(), 1e-3) << k;
  }
  EXPECT_EQ(wrong.MergeLandmarks(post_id, post_id).code(), StatusCode::kInvalidArgument);
}

// Two posts 1 m apart, seen together from every pose: one point cannot explain both, so the
// test refuses the merge (the likelihood ratio is far past its bound) and nothing changes.
TEST(SmootherSlamMergeTest, AMergeOfTwoPostsIsRefusedAndChangesNothing) {
  const RangeBearingModel sensor({0.1, 0.0, 0.0});
  SmootherSlam smoother(kStart, std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor,
                        SmootherOptions{}, 5.0);
  const Eigen::Vector2d a(2.0, 0.5), b(2.0, -0.5);
  Pose2 truth;
  auto seen_from = [&](const Pose2& pose) {
    return std::vector<RangeBearing>{Observation(sensor.Predict(pose, a, nullptr, nullptr)),
                                     Observation(sensor.Predict(pose, b, nullptr, nullptr))};
  };
  const std::vector<RangeBearing> first = seen_from(truth);
  const int64_t a_id = smoother.AddLandmark(first[0]), b_id = smoother.AddLandmark(first[1]);
  for (int k = 1; k <= 10; ++k) {
    const Increment step{0.05, 0.0};
    truth = ApplyEuler(truth, step).pose;
    smoother.Predict(step, 0.1);
    ASSERT_TRUE(smoother.Update(seen_from(truth), {{0, a_id, 0.0}, {1, b_id, 0.0}}).ok());
  }
  const std::vector<LandmarkEstimate> before = smoother.landmarks();
  const Status refused = smoother.MergeLandmarks(a_id, b_id);
  EXPECT_EQ(refused.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("would"), std::string::npos) << refused.message();
  const std::vector<LandmarkEstimate> after = smoother.landmarks();
  ASSERT_EQ(after.size(), before.size());
  for (size_t k = 0; k < after.size(); ++k) {
    EXPECT_EQ(after[k].position, before[k].position);
    EXPECT_EQ(after[k].sightings, before[k].sightings);
  }
}

}  // namespace
// A robot sighting's analytic Jacobians, offsets past both keyframes included, against central
// differences; also with the observed robot straight behind (the bearing wraps at pi).
TEST(SmootherTeamTest, ARobotSightingHasTheCentralDifferenceJacobians) {
  const RangeBearingModel sensor({0.12, 0.03, 0.1});
  for (const double behind : {0.0, 1.0}) {
    RobotSightingFactor factor;
    factor.offset = {0.3, -0.1, 0.2};
    factor.observed_offset = {-0.2, 0.25, -0.4};
    factor.z = {2.0, behind ? kPi - 0.01 : 0.3};
    factor.sqrt_information << 20.0, 3.0, 0.0, 40.0;
    const Eigen::Vector3d a(0.5, -0.3, 0.4 + behind * kPi);
    const Eigen::Vector3d b(behind ? -1.3 : 2.1, behind ? -1.2 : 1.1, -0.7);
    const double bias = 0.05;
    Eigen::Vector2d r, J_bias;
    Eigen::Matrix<double, 2, 3> J_a, J_b;
    EvaluateRobotSighting(factor, sensor, a, b, bias, &r, &J_a, &J_b, &J_bias);
    const auto residual = [&](const Eigen::Vector3d& pa, const Eigen::Vector3d& pb, double c) {
      Eigen::Vector2d out, unused_bias;
      Eigen::Matrix<double, 2, 3> unused_a, unused_b;
      EvaluateRobotSighting(factor, sensor, pa, pb, c, &out, &unused_a, &unused_b, &unused_bias);
      return out;
    };
    const double h = 1e-6;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d e = h * Eigen::Vector3d::Unit(i);
      const Eigen::Vector2d da = (residual(a + e, b, bias) - residual(a - e, b, bias)) / (2 * h);
      const Eigen::Vector2d db = (residual(a, b + e, bias) - residual(a, b - e, bias)) / (2 * h);
      EXPECT_LT((da - J_a.col(i)).norm(), 1e-5) << "keyframe a, column " << i;
      EXPECT_LT((db - J_b.col(i)).norm(), 1e-5) << "keyframe b, column " << i;
    }
    const Eigen::Vector2d dc = (residual(a, b, bias + h) - residual(a, b, bias - h)) / (2 * h);
    EXPECT_LT((dc - J_bias).norm(), 1e-5);
  }
}

// Two robots standing still, robot 0 known, robot 1 with a loose prior 0.5 m off: robot 0's
// sightings of robot 1 (noise-free, from two headings) put robot 1 where it is, and a team
// saved between them goes on bit for bit.
TEST(SmootherTeamTest, SightingsOfARobotPlaceItAndASavedTeamGoesOnBitForBit) {
  const RangeBearingModel sensor({0.0, 0.0, 0.0});
  const Pose2 truth{2.0, 1.0, 0.3};
  const PoseEstimate known{{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-10};
  const PoseEstimate loose{{2.3, 0.6, 0.3}, Eigen::Vector3d(0.25, 0.25, 1e-6).asDiagonal()};
  SmootherOptions options;
  const auto make = [&] {
    return SmootherSlam({known, loose}, std::make_shared<OdometryModel>(), MotionNoiseOptions{},
                        sensor, options, 5.0);
  };
  SmootherSlam team = make(), restored = make();
  EXPECT_EQ(team.robot_count(), 2);
  const Eigen::Vector2d landmark(1.0, 3.0);
  const auto step = [&](SmootherSlam* filter, int k) {
    filter->SelectRobot(0);
    filter->SetTime(k * 0.1);
    // Robot 0 turns on the spot between sightings; a landmark gives the window its solves.
    filter->Predict(Increment{0.0, 0.2}, 0.1);
    const Pose2 pose = filter->pose().pose;
    const Eigen::Vector2d z = sensor.Predict(pose, truth.translation(), nullptr, nullptr);
    EXPECT_TRUE(filter->ObserveRobot(1, Observation(z, kNoKnownId, 0.01, 0.005)).ok());
    const Eigen::Vector2d z_landmark = sensor.Predict(pose, landmark, nullptr, nullptr);
    if (filter->landmark_count() == 0) {
      filter->AddLandmark(Observation(z_landmark));
    } else {
      EXPECT_TRUE(filter->Update({Observation(z_landmark)}, {{0, 1}}).ok());
    }
  };
  for (int k = 0; k < 6; ++k) step(&team, k);
  StateWriter out;
  ASSERT_TRUE(team.SaveState(&out));
  const std::string bytes = out.Take();
  StateReader in(bytes);
  ASSERT_TRUE(restored.LoadState(&in).ok());
  for (int k = 6; k < 12; ++k) {
    step(&team, k);
    step(&restored, k);
  }
  team.Finish();
  restored.Finish();
  EXPECT_LT((team.robot_pose(1).pose.translation() - truth.translation()).norm(), 1e-3);
  ASSERT_EQ(team.graph().poses.size(), restored.graph().poses.size());
  for (size_t k = 0; k < team.graph().poses.size(); ++k) {
    EXPECT_EQ(team.graph().poses[k].x, restored.graph().poses[k].x) << "keyframe " << k;
  }
  EXPECT_EQ(team.ObserveRobot(0, Observation({1.0, 0.0})).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(team.ObserveRobot(2, Observation({1.0, 0.0})).code(), StatusCode::kInvalidArgument);
}

}  // namespace rsp::core
