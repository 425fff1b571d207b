#include "core/filter/ekf_slam.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <optional>
#include <random>

#include "core/common/state_io.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::core {
namespace {

RangeBearing Observation(const Eigen::Vector2d& z, double sigma_range = 0.01,
                         double sigma_bearing = 0.01) {
  RangeBearing observation;
  observation.range = z.x();
  observation.bearing = z.y();
  observation.covariance =
      Eigen::Vector2d(sigma_range * sigma_range, sigma_bearing * sigma_bearing).asDiagonal();
  return observation;
}

class EkfSlamTest : public ::testing::Test {
 protected:
  EkfSlamTest()
      : sensor_({0.1, 0.0, 0.0}),
        ekf_({{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-4},
             std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor_) {}

  int64_t AddLandmarkAt(const Eigen::Vector2d& l) {
    return ekf_.AddLandmark(Observation(sensor_.Predict(ekf_.pose().pose, l, nullptr, nullptr)));
  }

  void ExpectSymmetricPositiveSemiDefinite() {
    const Eigen::MatrixXd P = ekf_.covariance();
    EXPECT_LT((P - P.transpose()).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(P).eigenvalues().minCoeff(), -1e-12);
  }

  RangeBearingModel sensor_;
  EkfSlam ekf_;
};

TEST_F(EkfSlamTest, NewLandmarkCarriesFullCrossCovariance) {
  AddLandmarkAt({1.0, 0.5});
  ekf_.Predict({0.2, 0.1}, 1.0);
  const Eigen::MatrixXd before = ekf_.covariance();
  const Eigen::Vector2d z(0.8, -0.3);
  ekf_.AddLandmark(Observation(z));
  Eigen::Matrix<double, 2, 3> G_r;
  Eigen::Matrix2d G_z;
  sensor_.Invert(ekf_.pose().pose, z, &G_r, &G_z);
  const Eigen::MatrixXd P = ekf_.covariance();
  constexpr int kR = EkfSlam::kRobot;  // Pose, then the (here fixed) calibration.
  ASSERT_EQ(P.rows(), kR + 4);
  // P_new,all = G_r P_robot,all and P_new,new = G_r P_rr G_r^T + G_z R G_z^T.
  EXPECT_TRUE(P.block(kR + 2, 0, 2, kR + 2).isApprox(G_r * before.topRows(3)));
  EXPECT_TRUE(P.block(0, kR + 2, kR + 2, 2).isApprox((G_r * before.topRows(3)).transpose()));
  const Eigen::Matrix2d R = Observation(z).covariance;
  const Eigen::Matrix2d P_new =
      G_r * before.topLeftCorner<3, 3>() * G_r.transpose() + G_z * R * G_z.transpose();
  EXPECT_TRUE(P.block(kR + 2, kR + 2, 2, 2).isApprox(P_new));
  EXPECT_TRUE(P.topLeftCorner(kR + 2, kR + 2).isApprox(before));
}

// A post re-seen after a stretch and mapped a second time, then merged: the exact merge (the
// measurement that the two are one point, then one removed) gives the filter that associated
// right from the start, to second order in the errors: pose and map within 1 mm, covariance
// within 2 %.
TEST_F(EkfSlamTest, AMergeEqualsTheFilterThatAssociatedRightFromTheStart) {
  EkfSlam right({{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-4},
                std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor_);
  const Eigen::Vector2d post(1.5, 0.4), beacon(0.8, -1.2);
  const auto add = [&](EkfSlam* filter, const Eigen::Vector2d& l) {
    return filter->AddLandmark(
        Observation(sensor_.Predict(filter->pose().pose, l, nullptr, nullptr)));
  };
  const int64_t post_id = add(&ekf_, post), beacon_id = add(&ekf_, beacon);
  ASSERT_EQ(add(&right, post), post_id);
  ASSERT_EQ(add(&right, beacon), beacon_id);
  Pose2 truth;
  std::mt19937 noise(3);
  std::normal_distribution<double> unit;
  std::optional<int64_t> twin;  // The post's second landmark in ekf_.
  for (int k = 1; k <= 30; ++k) {
    const Increment step{0.05, 0.02};
    truth = ApplyEuler(truth, step).pose;
    const Increment measured{step.distance * (1 + 0.02 * unit(noise)),
                             step.dtheta + 0.002 * unit(noise)};
    ekf_.Predict(measured, 0.1);
    right.Predict(measured, 0.1);
    std::vector<RangeBearing> seen;
    for (const Eigen::Vector2d& l : {post, beacon}) {
      Eigen::Vector2d z = sensor_.Predict(truth, l, nullptr, nullptr);
      z += Eigen::Vector2d(0.01 * unit(noise), 0.01 * unit(noise));
      seen.push_back(Observation(z));
    }
    if (k == 15) twin = ekf_.AddLandmark(seen[0]);  // The revisit not recognised.
    const int64_t post_in_ekf = twin ? *twin : post_id;
    const std::vector<Match> matches =
        k == 15 ? std::vector<Match>{{1, beacon_id, 0.0}}
                : std::vector<Match>{{0, post_in_ekf, 0.0}, {1, beacon_id, 0.0}};
    ASSERT_TRUE(ekf_.Update(seen, matches).ok());
    ASSERT_TRUE(right.Update(seen, {{0, post_id, 0.0}, {1, beacon_id, 0.0}}).ok());
  }
  const Eigen::Vector2d apart = ekf_.landmark(post_id)->position - ekf_.landmark(*twin)->position;
  ASSERT_GT(apart.norm(), 1e-3) << "the twins differ before the merge";
  ASSERT_TRUE(ekf_.MergeLandmarks(post_id, *twin).ok());
  EXPECT_EQ(ekf_.landmark_count(), 2);
  EXPECT_FALSE(ekf_.landmark(*twin));
  EXPECT_EQ(ekf_.landmark(post_id)->sightings, right.landmark(post_id)->sightings);
  EXPECT_LT((ekf_.landmark(post_id)->position - right.landmark(post_id)->position).norm(), 1e-3);
  EXPECT_LT((ekf_.landmark(beacon_id)->position - right.landmark(beacon_id)->position).norm(),
            1e-3);
  EXPECT_LT((ekf_.pose().pose.vector() - right.pose().pose.vector()).norm(), 1e-3);
  const Eigen::MatrixXd P = ekf_.covariance(), Q = right.covariance();
  ASSERT_EQ(P.rows(), Q.rows());
  EXPECT_LT((P - Q).norm(), 0.02 * Q.norm());
  ExpectSymmetricPositiveSemiDefinite();
  EXPECT_EQ(ekf_.MergeLandmarks(post_id, post_id).code(), StatusCode::kInvalidArgument);
}

// A map that grew and then lost most of its landmarks (merges, maintenance) keeps a capacity
// larger than growth alone explains: its snapshot still loads, and both go on alike.
TEST_F(EkfSlamTest, AMapThatShrankAfterGrowingIsSavedAndLoaded) {
  std::vector<int64_t> ids;
  for (int k = 0; k < 60; ++k) ids.push_back(AddLandmarkAt({1.0 + 0.1 * k, 0.5}));
  for (int k = 0; k < 55; ++k) ekf_.RemoveLandmark(ids[k]);
  StateWriter saved;
  ASSERT_TRUE(ekf_.SaveState(&saved));
  EkfSlam loaded({{0.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-4},
                 std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor_);
  StateReader reader(saved.bytes());
  const Status status = loaded.LoadState(&reader);
  ASSERT_TRUE(status.ok()) << status.message();
  for (EkfSlam* filter : {&ekf_, &loaded}) {
    filter->Predict({0.1, 0.05}, 0.1);
    const RangeBearing z =
        Observation(sensor_.Predict(filter->pose().pose, {7.0, 0.6}, nullptr, nullptr));
    ASSERT_TRUE(filter->Update({z}, {{0, ids[59]}}).ok());
    for (int k = 0; k < 40; ++k) filter->AddLandmark(Observation({2.0 + 0.05 * k, 0.1}));
  }
  EXPECT_EQ(loaded.state(), ekf_.state());
  EXPECT_EQ(loaded.covariance(), ekf_.covariance());
}

TEST_F(EkfSlamTest, PredictionChangesOnlyRobotRowsAndColumns) {
  for (int k = 0; k < 5; ++k) AddLandmarkAt({1.0 + k, 0.5 * k});
  const Eigen::MatrixXd before = ekf_.covariance();
  const Eigen::VectorXd x_before = ekf_.state();
  ekf_.Predict({0.3, 0.2}, 0.5);
  const Eigen::MatrixXd after = ekf_.covariance();
  const int n = static_cast<int>(after.rows());
  EXPECT_TRUE(
      after.bottomRightCorner(n - 3, n - 3).isApprox(before.bottomRightCorner(n - 3, n - 3)));
  EXPECT_TRUE(ekf_.state().tail(n - 3).isApprox(x_before.tail(n - 3)));
  const MotionStep step = ApplyEuler(Pose2::FromVector(x_before.head<3>()), {0.3, 0.2});
  EXPECT_TRUE(
      after.topRightCorner(3, n - 3).isApprox(step.J_pose * before.topRightCorner(3, n - 3)));
  ExpectSymmetricPositiveSemiDefinite();
}

TEST_F(EkfSlamTest, RepeatedUpdatesKeepCovarianceSymmetricPsdAndShrinkIt) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<Eigen::Vector2d> truth = {{1.0, 0.3}, {0.8, -0.4}, {1.5, 0.0}};
  std::vector<int64_t> ids;
  for (const auto& l : truth) ids.push_back(AddLandmarkAt(l));
  const double initial_variance = ekf_.covariance()(EkfSlam::kRobot, EkfSlam::kRobot);
  Pose2 true_pose;
  for (int step = 0; step < 200; ++step) {
    const Increment increment{0.005, 0.002};
    true_pose = ApplyEuler(true_pose, increment).pose;
    ekf_.Predict(increment, 0.1);
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t k = 0; k < truth.size(); ++k) {
      const Eigen::Vector2d z = sensor_.Predict(true_pose, truth[k], nullptr, nullptr);
      observations.push_back(Observation({z.x() + noise(rng), z.y() + noise(rng)}));
      matches.push_back({static_cast<int>(k), ids[k], 0.0});
    }
    ekf_.Update(observations, matches);
  }
  ExpectSymmetricPositiveSemiDefinite();
  EXPECT_LT(ekf_.covariance()(EkfSlam::kRobot, EkfSlam::kRobot), initial_variance);
  for (size_t k = 0; k < truth.size(); ++k) {
    EXPECT_LT((ekf_.landmarks()[k].position - truth[k]).norm(), 0.05);
  }
  EXPECT_LT((ekf_.pose().pose.translation() - true_pose.translation()).norm(), 0.05);
}

TEST_F(EkfSlamTest, BatchedUpdateEqualsSequentialUpdatesWhenLinear) {
  // With the robot pose known exactly the measurement model is the only non-linearity; from the
  // same prior, one batched update and two sequential ones agree to first order.
  EkfSlam sequential({{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-4},
                     std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor_);
  const Eigen::Vector2d a(1.0, 0.2), b(0.7, -0.5);
  for (EkfSlam* filter : {&ekf_, &sequential}) {
    filter->AddLandmark(Observation(sensor_.Predict({}, a, nullptr, nullptr), 0.05, 0.05));
    filter->AddLandmark(Observation(sensor_.Predict({}, b, nullptr, nullptr), 0.05, 0.05));
  }
  const Eigen::Vector2d za = sensor_.Predict({}, a, nullptr, nullptr) + Eigen::Vector2d(1e-4, 0);
  const Eigen::Vector2d zb = sensor_.Predict({}, b, nullptr, nullptr) - Eigen::Vector2d(0, 1e-4);
  ekf_.Update({Observation(za), Observation(zb)}, {{0, 1, 0}, {1, 2, 0}});
  sequential.Update({Observation(za)}, {{0, 1, 0}});
  sequential.Update({Observation(zb)}, {{0, 2, 0}});
  EXPECT_LT((ekf_.state() - sequential.state()).norm(), 1e-6);
  EXPECT_LT((ekf_.covariance() - sequential.covariance()).norm(), 1e-8);
}

TEST_F(EkfSlamTest, RemovingALandmarkKeepsTheOthersExactly) {
  const int64_t a = AddLandmarkAt({1.0, 0.3});
  const int64_t b = AddLandmarkAt({0.8, -0.4});
  const int64_t c = AddLandmarkAt({1.5, 0.0});
  ekf_.Predict({0.1, 0.05}, 0.1);
  const Eigen::MatrixXd before = ekf_.covariance();
  ekf_.RemoveLandmark(b);
  const Eigen::MatrixXd after = ekf_.covariance();
  constexpr int kR = EkfSlam::kRobot;
  ASSERT_EQ(after.rows(), kR + 4);
  std::vector<int> kept;
  for (int i = 0; i < kR + 2; ++i) kept.push_back(i);  // The robot block and landmark a.
  kept.push_back(kR + 4);                              // Landmark c.
  kept.push_back(kR + 5);
  for (int i = 0; i < kR + 4; ++i) {
    for (int j = 0; j < kR + 4; ++j) EXPECT_DOUBLE_EQ(after(i, j), before(kept[i], kept[j]));
  }
  EXPECT_EQ(ekf_.landmark_count(), 2);
  EXPECT_EQ(ekf_.landmarks()[0].id, a);
  EXPECT_EQ(ekf_.landmarks()[1].id, c);
  EXPECT_EQ(ekf_.PredictObservation(c).z_hat,
            sensor_.Predict(ekf_.pose().pose, ekf_.landmarks()[1].position, nullptr, nullptr));
}

TEST_F(EkfSlamTest, JointPredictionHasEachLandmarksOwnBlockAndTheirCorrelation) {
  const int64_t a = AddLandmarkAt({1.0, 0.3});
  const int64_t b = AddLandmarkAt({0.8, -0.4});
  ekf_.Predict({0.1, 0.05}, 0.1);  // Robot uncertainty, which both predictions share.
  const JointPrediction joint = ekf_.PredictJointObservation({b, a});
  ASSERT_EQ(joint.covariance.rows(), 4);
  const LandmarkPrediction pb = ekf_.PredictObservation(b), pa = ekf_.PredictObservation(a);
  EXPECT_LT((joint.z_hat.head<2>() - pb.z_hat).norm(), 1e-12);
  EXPECT_LT((joint.z_hat.tail<2>() - pa.z_hat).norm(), 1e-12);
  const Eigen::Matrix2d own_b = joint.covariance.topLeftCorner(2, 2);
  const Eigen::Matrix2d own_a = joint.covariance.bottomRightCorner(2, 2);
  const Eigen::Matrix2d cross = joint.covariance.topRightCorner(2, 2);
  EXPECT_LT((own_b - pb.covariance).norm(), 1e-12);
  EXPECT_LT((own_a - pa.covariance).norm(), 1e-12);
  EXPECT_GT(cross.norm(), 1e-6);
  EXPECT_LT((joint.covariance - joint.covariance.transpose()).norm(), 1e-12);
}

TEST_F(EkfSlamTest, GrowingPastCapacityKeepsTheState) {
  std::vector<Eigen::Vector2d> truth;
  for (int k = 0; k < 100; ++k) truth.emplace_back(0.5 + 0.01 * k, 0.2 - 0.003 * k);
  for (const auto& l : truth) AddLandmarkAt(l);
  const auto landmarks = ekf_.landmarks();
  ASSERT_EQ(landmarks.size(), truth.size());
  for (size_t k = 0; k < truth.size(); ++k)
    EXPECT_LT((landmarks[k].position - truth[k]).norm(), 1e-9);
  ExpectSymmetricPositiveSemiDefinite();
}

TEST_F(EkfSlamTest, AddingLandmarksReallocatesOnlyWhenCapacityGrowsByHalf) {
  // 1,000 landmarks: the covariance is reallocated (its capacity, hence memory, changes) about
  // log1.5(2003 / 35) = 10 times, not once per landmark as in MRPT's EKF.
  int reallocations = 0;
  for (int k = 0; k < 1000; ++k) {
    const size_t before = ekf_.memory_bytes();
    AddLandmarkAt({1.0 + 0.001 * k, 0.5});
    reallocations += ekf_.memory_bytes() > before + sizeof(double) * 4 * 1024;
  }
  EXPECT_LE(reallocations, 11);
  EXPECT_GE(ekf_.memory_bytes(), sizeof(double) * 2003 * 2003);
  EXPECT_LE(ekf_.memory_bytes(), 2.25 * sizeof(double) * 2003 * 2003 + (1 << 20));
}

TEST_F(EkfSlamTest, FindsLandmarksByKnownIdAndNearTheSensor) {
  RangeBearing z = Observation(sensor_.Predict({}, {1.0, 0.0}, nullptr, nullptr));
  z.known_id = 17;
  const int64_t id = ekf_.AddLandmark(z);
  AddLandmarkAt({5.0, 5.0});
  EXPECT_EQ(ekf_.FindByKnownId(17), id);
  EXPECT_FALSE(ekf_.FindByKnownId(18).has_value());
  EXPECT_EQ(ekf_.LandmarksNearSensor(2.0), std::vector<int64_t>{id});
}

// Nothing measures the map's global heading, so no estimator can know it better than its prior.
// Driven in a circle among three landmarks with noisy odometry and sightings (seeded), the plain
// EKF, linearised at estimates that differ from step to step, ends surer of its heading
// than its prior allowed (the spurious information that turns its maps); with the observability
// constraint it keeps at least the prior's variance.
double HeadingVarianceAfterACircle(const EkfOptions& options) {
  const RangeBearingModel sensor({0.0, 0.0, 0.0});
  constexpr double kPriorHeadingVariance = 0.01;
  const PoseEstimate start{{0.0, 0.0, 0.0},
                           Eigen::Vector3d(1e-6, 1e-6, kPriorHeadingVariance).asDiagonal()};
  EkfSlam ekf(start, std::make_shared<OdometryModel>(), MotionNoiseOptions{}, sensor, {}, options);
  const std::vector<Eigen::Vector2d> landmarks = {{2.0, 1.0}, {0.0, 3.0}, {-1.5, 1.5}};
  Pose2 truth = start.pose;
  std::vector<int64_t> ids;
  for (const auto& l : landmarks) {
    ids.push_back(ekf.AddLandmark(Observation(sensor.Predict(truth, l, nullptr, nullptr))));
  }
  const OdometryModel model;
  std::mt19937 random(7);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (int k = 0; k < 200; ++k) {  // Two laps of a circle of radius 1.6 m.
    const Increment step{0.1, 0.0628};
    truth = model.Apply(truth, step).pose;
    ekf.Predict({step.distance + noise(random), step.dtheta + 0.5 * noise(random)}, 0.1);
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t j = 0; j < landmarks.size(); ++j) {
      matches.push_back({static_cast<int>(j), ids[j], 0.0});
      const Eigen::Vector2d z = sensor.Predict(truth, landmarks[j], nullptr, nullptr);
      observations.push_back(Observation(z + Eigen::Vector2d(noise(random), noise(random))));
    }
    EXPECT_TRUE(ekf.Update(observations, matches).ok());
  }
  const double variance = ekf.pose().covariance(2, 2);
  EXPECT_GT(variance, 0.0);
  return variance / kPriorHeadingVariance;
}

TEST(EkfObservabilityTest, TheConstrainedEkfGainsNoInformationAboutTheGlobalHeading) {
  EXPECT_LT(HeadingVarianceAfterACircle({}), 0.9) << "the plain EKF's spurious information";
  EkfOptions constrained;
  constrained.observability_constraint_heading_sigma_rad = 10.0;  // Always on.
  EXPECT_GT(HeadingVarianceAfterACircle(constrained), 0.99);
}

}  // namespace
}  // namespace rsp::core
