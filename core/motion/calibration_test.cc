#include "core/motion/calibration.h"

#include <gtest/gtest.h>

#include "core/filter/ekf_slam.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"
#include "core/testing/numeric_diff.h"

namespace rsp::core {
namespace {

TEST(CalibrationTest, CalibrateAndItsJacobianMatchCentralDifferences) {
  for (const bool per_second : {true, false}) {
    const Calibration c{1.05, 0.7, 0.02, 0.0};
    const Increment increment{0.03, -0.01};
    const double dt = 0.1;
    Eigen::Matrix<double, 2, 3> J_c;
    const Increment calibrated = Calibrate(increment, dt, c, per_second, &J_c);
    EXPECT_DOUBLE_EQ(calibrated.distance, 1.05 * 0.03);
    EXPECT_DOUBLE_EQ(calibrated.dtheta, 0.7 * -0.01 + 0.02 * (per_second ? dt : 0.03));
    const auto of_c = [&](const Eigen::VectorXd& v) -> Eigen::VectorXd {
      Calibration moved;
      moved.set_odometry(v);
      const Increment out = Calibrate(increment, dt, moved, per_second);
      return Eigen::Vector2d(out.distance, out.dtheta);
    };
    EXPECT_LT((J_c - testing::NumericJacobian(of_c, c.odometry())).norm(), 1e-8);
  }
}

TEST(CalibrationTest, DisabledPartsHaveNoPriorAndNoWalk) {
  CalibrationOptions options;
  EXPECT_TRUE(OdometryCalibrationPrior(options).isZero());
  EXPECT_TRUE(OdometryCalibrationWalk(options, 1.0).isZero());
  options.odometry = true;
  EXPECT_DOUBLE_EQ(OdometryCalibrationPrior(options)(1, 1), 0.2 * 0.2);
  EXPECT_DOUBLE_EQ(OdometryCalibrationWalk(options, 2.0)(2, 2), 2e-8);
  options.turn_scale_sigma = -1;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
}

// The EKF with every calibration state on: its prediction and measurement Jacobians over the
// 7-state robot block, checked through the covariances they propagate.
class CalibratedEkfTest : public ::testing::Test {
 protected:
  CalibratedEkfTest() : sensor_({0.1, 0.05, 0.02}), ekf_(Make()) {}

  EkfSlam Make() {
    setup_.options.odometry = true;
    setup_.options.range_bias = true;
    setup_.options.range_bias_var_per_s = 1e-6;
    setup_.turn_bias_per_second = true;
    return EkfSlam({{0.5, -0.2, 0.3}, Eigen::Matrix3d::Identity() * 1e-4},
                   std::make_shared<VelocityModel>(), noise_, sensor_, setup_);
  }

  RangeBearingModel sensor_;
  MotionNoiseOptions noise_;
  CalibrationSetup setup_;
  EkfSlam ekf_;
};

TEST_F(CalibratedEkfTest, PredictionCovarianceIsFPFtPlusQWithANumericF) {
  const Eigen::MatrixXd P0 = ekf_.covariance();
  const Eigen::VectorXd x0 = ekf_.state();
  ASSERT_EQ(x0.size(), EkfSlam::kRobot);
  const Increment increment{0.2, 0.15};
  const double dt = 0.5;
  ekf_.Predict(increment, dt);
  const VelocityModel model;
  const auto f = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
    Calibration c;
    c.set_odometry(x.segment<3>(3));
    const Increment moved = Calibrate(increment, dt, c, true);
    Eigen::VectorXd out = x;
    out.head<3>() = model.Apply(Pose2::FromVector(x.head<3>()), moved).pose.vector();
    return out;
  };
  const Eigen::MatrixXd F = testing::NumericJacobian(f, x0, {2});
  Calibration c0;
  const Increment moved = Calibrate(increment, dt, c0, true);
  const MotionStep step = model.Apply(Pose2::FromVector(x0.head<3>()), moved);
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(7, 7);
  Q.topLeftCorner<3, 3>() = ProcessNoise(step, moved, dt, noise_);
  Q.block<3, 3>(3, 3) = OdometryCalibrationWalk(setup_.options, dt);
  Q(6, 6) = 1e-6 * dt;
  const Eigen::MatrixXd expected = F * P0 * F.transpose() + Q;
  EXPECT_LT((ekf_.covariance() - expected).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((ekf_.state() - f(x0)).norm(), 1e-12);
  // The calibration's uncertainty reached the pose: cross-covariances are no longer zero.
  EXPECT_GT(std::abs(ekf_.covariance()(2, 4)), 1e-4);
}

TEST_F(CalibratedEkfTest, MeasurementAndInitialisationCarryTheRangeBias) {
  ekf_.Predict({0.2, 0.15}, 0.5);
  const Eigen::VectorXd x_robot = ekf_.state();
  const Eigen::MatrixXd P_robot = ekf_.covariance();
  RangeBearing z;
  z.range = 2.0;
  z.bearing = 0.4;
  z.covariance = Eigen::Vector2d(0.01, 0.0004).asDiagonal();
  const int64_t id = ekf_.AddLandmark(z);

  // The new landmark: l = g(robot block, z) = Invert(pose, (r - b_r, bearing)).
  const auto g = [&](const Eigen::VectorXd& v) -> Eigen::VectorXd {
    return sensor_.Invert(Pose2::FromVector(v.head<3>()), {v(7) - v(6), v(8)}, nullptr, nullptr);
  };
  Eigen::VectorXd v(9);
  v << x_robot, z.range, z.bearing;
  const Eigen::MatrixXd G = testing::NumericJacobian(g, v);
  Eigen::MatrixXd Pv = Eigen::MatrixXd::Zero(9, 9);
  Pv.topLeftCorner(7, 7) = P_robot;
  Pv.bottomRightCorner(2, 2) = z.covariance;
  const Eigen::MatrixXd P = ekf_.covariance();
  EXPECT_LT((P.bottomRightCorner(2, 2) - G * Pv * G.transpose()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((ekf_.state().tail<2>() - g(v)).norm(), 1e-12);

  // Its predicted measurement h(x) = Predict(pose, l) + (b_r, 0), and H P H^T over all 9 states.
  const auto h = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
    Eigen::Vector2d out =
        sensor_.Predict(Pose2::FromVector(x.head<3>()), x.tail<2>(), nullptr, nullptr);
    out.x() += x(6);
    return out;
  };
  const Eigen::MatrixXd H = testing::NumericJacobian(h, ekf_.state());
  const LandmarkPrediction prediction = ekf_.PredictObservation(id);
  EXPECT_LT((prediction.z_hat - h(ekf_.state())).norm(), 1e-12);
  EXPECT_LT((prediction.covariance - H * P * H.transpose()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST_F(CalibratedEkfTest, ReportsItsCalibrationAndInflatesOnlyThePose) {
  const std::optional<CalibrationEstimate> calibration = ekf_.calibration();
  ASSERT_TRUE(calibration.has_value());
  EXPECT_DOUBLE_EQ(calibration->mean.turn_scale, 1.0);
  EXPECT_DOUBLE_EQ(calibration->sigma(1), 0.2);
  EXPECT_DOUBLE_EQ(calibration->sigma(3), 0.1);
  const Eigen::MatrixXd before = ekf_.covariance();
  ASSERT_TRUE(ekf_.InflatePoseCovariance(Eigen::Vector3d(0.01, 0.02, 0.03).asDiagonal()));
  Eigen::MatrixXd added = Eigen::MatrixXd::Zero(7, 7);
  added.topLeftCorner<3, 3>() = Eigen::Vector3d(0.01, 0.02, 0.03).asDiagonal();
  EXPECT_LT((ekf_.covariance() - before - added).cwiseAbs().maxCoeff(), 1e-15);
}

}  // namespace
}  // namespace rsp::core
