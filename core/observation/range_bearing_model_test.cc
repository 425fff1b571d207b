#include "core/observation/range_bearing_model.h"

#include <gtest/gtest.h>

#include <random>

#include "core/testing/numeric_diff.h"

namespace rsp::core {
namespace {

struct Case {
  Pose2 robot;
  Eigen::Vector2d landmark;
};

// Identity, random, heading near +-pi, and a landmark straight behind (bearing near +-pi).
std::vector<Case> TestCases() {
  std::vector<Case> cases = {{{0, 0, 0}, {1, 0}},
                             {{0, 0, kPi - 1e-5}, {-2, 0.001}},
                             {{1, 1, -kPi + 1e-5}, {0, 1.0001}},
                             {{0, 0, 0}, {-1.5, -1e-4}}};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 6; ++k)
    cases.push_back({{u(rng), u(rng), WrapAngle(u(rng))}, {u(rng), u(rng)}});
  return cases;
}

class RangeBearingModelTest : public ::testing::TestWithParam<Pose2> {};

TEST_P(RangeBearingModelTest, PredictJacobiansMatchCentralDifferences) {
  const RangeBearingModel model(GetParam());
  for (const Case& c : TestCases()) {
    Eigen::Matrix<double, 2, 3> J_z_robot;
    Eigen::Matrix2d J_z_landmark;
    model.Predict(c.robot, c.landmark, &J_z_robot, &J_z_landmark);
    const auto of_robot = [&](const Eigen::VectorXd& p) -> Eigen::VectorXd {
      return model.Predict({p(0), p(1), p(2)}, c.landmark, nullptr, nullptr);
    };
    const auto of_landmark = [&](const Eigen::VectorXd& l) -> Eigen::VectorXd {
      return model.Predict(c.robot, l, nullptr, nullptr);
    };
    EXPECT_LT((J_z_robot - testing::NumericJacobian(of_robot, c.robot.vector(), {1})).norm(), 1e-5);
    EXPECT_LT((J_z_landmark - testing::NumericJacobian(of_landmark, c.landmark, {1})).norm(), 1e-5);
  }
}

TEST_P(RangeBearingModelTest, InvertJacobiansMatchCentralDifferences) {
  const RangeBearingModel model(GetParam());
  for (const Case& c : TestCases()) {
    const Eigen::Vector2d z = model.Predict(c.robot, c.landmark, nullptr, nullptr);
    Eigen::Matrix<double, 2, 3> J_l_robot;
    Eigen::Matrix2d J_l_z;
    model.Invert(c.robot, z, &J_l_robot, &J_l_z);
    const auto of_robot = [&](const Eigen::VectorXd& p) -> Eigen::VectorXd {
      return model.Invert({p(0), p(1), p(2)}, z, nullptr, nullptr);
    };
    const auto of_z = [&](const Eigen::VectorXd& zz) -> Eigen::VectorXd {
      return model.Invert(c.robot, zz, nullptr, nullptr);
    };
    EXPECT_LT((J_l_robot - testing::NumericJacobian(of_robot, c.robot.vector())).norm(), 1e-5);
    EXPECT_LT((J_l_z - testing::NumericJacobian(of_z, z)).norm(), 1e-5);
  }
}

TEST_P(RangeBearingModelTest, InvertUndoesPredict) {
  const RangeBearingModel model(GetParam());
  for (const Case& c : TestCases()) {
    const Eigen::Vector2d z = model.Predict(c.robot, c.landmark, nullptr, nullptr);
    EXPECT_LT((model.Invert(c.robot, z, nullptr, nullptr) - c.landmark).norm(), 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(Mounts, RangeBearingModelTest,
                         ::testing::Values(Pose2{0, 0, 0}, Pose2{0.1, 0, 0}, Pose2{3.78, 0.5, 0},
                                           Pose2{-0.2, 0.1, 0.3}));

TEST(RangeBearingModelTest, OffsetSensorSeesLandmarkAheadAtReducedRange) {
  const RangeBearingModel model({3.78, 0.5, 0.0});
  const Eigen::Vector2d z = model.Predict({0, 0, 0}, {10.0, 0.5}, nullptr, nullptr);
  EXPECT_NEAR(z.x(), 10.0 - 3.78, 1e-12);
  EXPECT_NEAR(z.y(), 0.0, 1e-12);
}

}  // namespace
}  // namespace rsp::core
