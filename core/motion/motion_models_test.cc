#include "core/motion/motion_models.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>

#include "core/testing/numeric_diff.h"

namespace rsp::core {
namespace {

using ApplyFunction = MotionStep (*)(const Pose2&, const Increment&);

// Poses at identity, random, and with headings just either side of +-pi.
std::vector<Pose2> TestPoses() {
  std::vector<Pose2> poses = {{0, 0, 0}, {1.0, -2.0, kPi - 1e-4}, {-0.5, 0.3, -kPi + 1e-4}};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 5; ++k) poses.push_back({u(rng), u(rng), WrapAngle(u(rng))});
  return poses;
}

std::vector<Increment> TestIncrements() {
  return {{0.0, 0.0}, {0.01, 0.0}, {0.02, 1e-8}, {-0.03, 0.2}, {0.5, -1.0}, {0.002, 0.003}};
}

void ExpectJacobiansMatchCentralDifferences(ApplyFunction apply) {
  for (const Pose2& pose : TestPoses()) {
    for (const Increment& increment : TestIncrements()) {
      const MotionStep step = apply(pose, increment);
      const auto of_pose = [&](const Eigen::VectorXd& p) -> Eigen::VectorXd {
        return apply({p(0), p(1), p(2)}, increment).pose.vector();
      };
      const auto of_increment = [&](const Eigen::VectorXd& u) -> Eigen::VectorXd {
        return apply(pose, {u(0), u(1)}).pose.vector();
      };
      EXPECT_TRUE(
          step.J_pose.isApprox(testing::NumericJacobian(of_pose, pose.vector(), {2}), 1e-5) ||
          (step.J_pose - testing::NumericJacobian(of_pose, pose.vector(), {2})).norm() < 1e-6)
          << "J_pose at theta " << pose.theta << ", d " << increment.distance;
      const Eigen::MatrixXd numeric = testing::NumericJacobian(
          of_increment, Eigen::Vector2d(increment.distance, increment.dtheta), {2});
      EXPECT_LT((step.J_increment - numeric).norm(), 1e-5)
          << "J_increment at theta " << pose.theta << ", d " << increment.distance << ", dtheta "
          << increment.dtheta;
    }
  }
}

TEST(MotionModelTest, EulerJacobiansMatchCentralDifferences) {
  ExpectJacobiansMatchCentralDifferences(&ApplyEuler);
}

TEST(MotionModelTest, ArcJacobiansMatchCentralDifferences) {
  ExpectJacobiansMatchCentralDifferences(&ApplyArc);
}

TEST(MotionModelTest, ZeroControlKeepsPose) {
  const Pose2 pose{1.0, 2.0, 0.5};
  for (const auto& model : {MakeMotionModel({MotionModelType::kOdometry, {}, {}}),
                            MakeMotionModel({MotionModelType::kVelocity, {}, {}}),
                            MakeMotionModel({MotionModelType::kAckermann, {}, {}})}) {
    const MotionStep step = model->Apply(pose, model->ToIncrement(Eigen::Vector2d::Zero(), 0.1));
    EXPECT_DOUBLE_EQ(step.pose.x, pose.x);
    EXPECT_DOUBLE_EQ(step.pose.y, pose.y);
    EXPECT_DOUBLE_EQ(step.pose.theta, pose.theta);
  }
}

TEST(MotionModelTest, EulerStepIsThePapersEquationOne) {
  const MotionStep step = ApplyEuler({1.0, 1.0, kPi / 2}, {0.5, 0.1});
  EXPECT_NEAR(step.pose.x, 1.0, 1e-12);
  EXPECT_NEAR(step.pose.y, 1.5, 1e-12);
  EXPECT_NEAR(step.pose.theta, kPi / 2 + 0.1, 1e-12);
}

TEST(MotionModelTest, ArcOfQuarterCircleEndsOnTheCircle) {
  // Radius 1 m, turning left by pi/2 from the origin heading +x ends at (1, 1) heading +y.
  const MotionStep step = ApplyArc({0, 0, 0}, {kPi / 2, kPi / 2});
  EXPECT_NEAR(step.pose.x, 1.0, 1e-12);
  EXPECT_NEAR(step.pose.y, 1.0, 1e-12);
  EXPECT_NEAR(step.pose.theta, kPi / 2, 1e-12);
}

TEST(MotionModelTest, HeadingStaysWrappedAcrossPi) {
  const MotionStep step = ApplyEuler({0, 0, kPi - 0.05}, {0.0, 0.1});
  EXPECT_NEAR(step.pose.theta, -kPi + 0.05, 1e-12);
}

TEST(AckermannModelTest, EncoderSpeedBecomesAxleSpeedAndTurnsByTanSteering) {
  const AckermannOptions options;  // L = 2.83 m, H = 0.76 m.
  const AckermannModel model(options);
  const Increment straight = model.ToIncrement({2.0, 0.0}, 0.5);
  EXPECT_DOUBLE_EQ(straight.distance, 1.0);
  EXPECT_DOUBLE_EQ(straight.dtheta, 0.0);
  const double steering = 0.2;
  const Increment turning = model.ToIncrement({2.0, steering}, 0.5);
  const double axle_speed = 2.0 / (1.0 - std::tan(steering) * 0.76 / 2.83);
  EXPECT_NEAR(turning.distance, axle_speed * 0.5, 1e-12);
  EXPECT_NEAR(turning.dtheta, axle_speed * 0.5 * std::tan(steering) / 2.83, 1e-12);
}

TEST(ProcessNoiseTest, IsSymmetricPositiveSemiDefiniteAndScalesWithKappa) {
  MotionNoiseOptions noise;
  const Increment increment{0.02, 0.01};
  const MotionStep step = ApplyEuler({0.3, 0.1, 1.0}, increment);
  const Eigen::Matrix3d Q = ProcessNoise(step, increment, 0.01, noise);
  EXPECT_TRUE(Q.isApprox(Q.transpose()));
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(Q).eigenvalues().minCoeff(), -1e-15);
  noise.kappa = 2.5;
  EXPECT_TRUE(ProcessNoise(step, increment, 0.01, noise).isApprox(2.5 * Q));
}

TEST(ProcessNoiseTest, DoesNotDependOnTheOdometryRate) {
  // One 0.1 m step and ten 0.01 m steps accumulate the same distance variance on a straight line.
  const MotionNoiseOptions noise;
  const Eigen::Matrix2d one = IncrementCovariance({0.1, 0.0}, noise);
  const Eigen::Matrix2d ten = 10.0 * IncrementCovariance({0.01, 0.0}, noise);
  EXPECT_TRUE(one.isApprox(ten));
}

TEST(MotionOptionsTest, ValidateNamesTheBadField) {
  MotionModelOptions options;
  options.noise.kappa = -1.0;
  EXPECT_NE(options.Validate().message().find("motion.noise.kappa"), std::string::npos);
  options = {};
  options.type = MotionModelType::kAckermann;
  options.ackermann.wheelbase_m = 0.0;
  EXPECT_NE(options.Validate().message().find("motion.ackermann.wheelbase_m"), std::string::npos);
}

}  // namespace
}  // namespace rsp::core
