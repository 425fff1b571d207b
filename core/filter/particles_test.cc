#include "core/filter/particles.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace rsp::core {
namespace {

TEST(ParticlesTest, LogSumExpIsExactFarOutsideDoubleRange) {
  EXPECT_NEAR(LogSumExp({-1000.0, -1000.0}), -1000.0 + std::log(2.0), 1e-12);
  EXPECT_NEAR(LogSumExp({1000.0, 0.0}), 1000.0, 1e-12);
  EXPECT_EQ(LogSumExp({}), -std::numeric_limits<double>::infinity());
}

TEST(ParticlesTest, TenThousandLandmarkLikelihoodsDoNotUnderflow) {
  // Each particle's weight is a product of 10,000 likelihoods of about e^-20: 1e-86859 in
  // linear space, far below the smallest double; in log space the ratios survive (to the
  // rounding of summing 10,000 terms of magnitude 20).
  std::vector<double> log_weights(3, 0.0);
  for (int landmark = 0; landmark < 10000; ++landmark) {
    log_weights[0] += -20.0;
    log_weights[1] += -20.0 - 1e-4;  // e^-1 times the first after 10,000 terms.
    log_weights[2] += -20.0 - 2e-4;
  }
  NormalizeLogWeights(&log_weights);
  const double total = 1.0 + std::exp(-1.0) + std::exp(-2.0);
  EXPECT_NEAR(std::exp(log_weights[0]), 1.0 / total, 1e-7);
  EXPECT_NEAR(std::exp(log_weights[1]), std::exp(-1.0) / total, 1e-7);
  EXPECT_NEAR(std::exp(log_weights[2]), std::exp(-2.0) / total, 1e-7);
}

TEST(ParticlesTest, AllImpossibleWeightsResetToUniform) {
  const double kNegInf = -std::numeric_limits<double>::infinity();
  std::vector<double> log_weights(4, kNegInf);
  NormalizeLogWeights(&log_weights);
  for (const double w : log_weights) EXPECT_DOUBLE_EQ(w, -std::log(4.0));
  EXPECT_NEAR(EffectiveSampleSize(log_weights), 4.0, 1e-12);
}

TEST(ParticlesTest, EffectiveSampleSizeOfOneHeavyParticleIsOne) {
  std::vector<double> log_weights = {0.0, -800.0, -800.0, -800.0};
  NormalizeLogWeights(&log_weights);
  EXPECT_NEAR(EffectiveSampleSize(log_weights), 1.0, 1e-12);
}

TEST(ParticlesTest, SystematicResamplingCopiesInProportionToWeight) {
  // Low variance: each particle gets floor(N w) or ceil(N w) copies, whatever the draw.
  std::vector<double> log_weights = {std::log(0.5), std::log(0.25), std::log(0.125),
                                     std::log(0.125)};
  Random random(7);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<double> big;
    for (const double w : log_weights) big.insert(big.end(), 25, w - std::log(25.0));
    const std::vector<int> parents = SystematicResample(big, random);
    ASSERT_EQ(parents.size(), 100u);
    std::vector<int> copies(4, 0);
    for (const int parent : parents) ++copies[parent / 25];
    EXPECT_NEAR(copies[0], 50, 1);
    EXPECT_NEAR(copies[1], 25, 1);
    EXPECT_NEAR(copies[2], 12.5, 1);
    EXPECT_NEAR(copies[3], 12.5, 1);
    for (size_t i = 1; i < parents.size(); ++i) EXPECT_LE(parents[i - 1], parents[i]);
  }
}

TEST(ParticlesTest, GaussianDrawsHaveTheRequestedMomentsAndRepeatPerSeed) {
  Random random(42);
  Eigen::Matrix2d covariance;
  covariance << 4.0, 1.2, 1.2, 1.0;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Matrix2d second = Eigen::Matrix2d::Zero();
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d v = SampleGaussian(covariance, random);
    mean += v / n;
    second += v * v.transpose() / n;
  }
  EXPECT_LT(mean.norm(), 0.02);
  EXPECT_LT((second - covariance).cwiseAbs().maxCoeff(), 0.05);
  Random a(3), b(3);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(StandardNormal(a), StandardNormal(b));
}

TEST(ParticlesTest, PoseMomentsUseTheCircularMeanAcrossPi) {
  const std::vector<Pose2> poses = {{0.0, 0.0, kPi - 0.1}, {2.0, 0.0, -kPi + 0.1}};
  const std::vector<double> log_weights(2, std::log(0.5));
  const PoseMoments moments = WeightedPoseMoments(poses, log_weights);
  EXPECT_NEAR(std::abs(moments.mean.theta), kPi, 1e-9);
  EXPECT_NEAR(moments.mean.x, 1.0, 1e-12);
  EXPECT_NEAR(moments.covariance(2, 2), 0.01, 1e-9);
  EXPECT_NEAR(moments.covariance(0, 0), 1.0, 1e-12);
}

TEST(ParticlesTest, OptionsRejectEmptyFiltersAndBadThresholds) {
  ParticleOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.pose_particles = 0;
  EXPECT_NE(options.Validate().message().find("pose_particles"), std::string::npos);
  options = {};
  options.resample_ess_fraction = 1.5;
  EXPECT_NE(options.Validate().message().find("resample_ess_fraction"), std::string::npos);
}

TEST(ParticleBudgetTest, AimsAtFourFifthsOfTheBudgetAndGrowsAtMostTwofold) {
  ParticleOptions options;
  options.pose_particles = 1000;
  options.min_pose_particles = 20;
  EXPECT_EQ(ParticleBudget(options).Count(100), 1000);  // No budget: pose_particles.
  options.max_scan_ms = 2.0;
  ParticleBudget budget(options);
  EXPECT_EQ(budget.Count(100), 200);  // Nothing measured yet: twofold at most.
  budget.Record(100, 1.0);            // 0.01 ms per particle: 160 fit in 80 % of 2 ms.
  EXPECT_EQ(budget.Count(100), 160);
  EXPECT_EQ(budget.Count(50), 100);
  budget.Record(160, 16.0);  // One slow update (0.1 ms each) moves the cost a quarter.
  EXPECT_NEAR(budget.cost_per_particle_ms(), 0.75 * 0.01 + 0.25 * 0.1, 1e-12);
  EXPECT_EQ(budget.Count(160), 49);  // 1.6 ms / 0.0325 ms.
  for (int k = 0; k < 20; ++k) budget.Record(100, 100.0);
  EXPECT_EQ(budget.Count(100), 20);  // Never below min_pose_particles.
}

TEST(ParticleOptionsTest, ABudgetNeedsAMinimumWithinTheCount) {
  ParticleOptions options;
  options.max_scan_ms = 5.0;
  options.min_pose_particles = 200;
  const Status status = options.Validate();
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("min_pose_particles (200) must not exceed pose_particles (100)"),
            std::string::npos)
      << status.message();
  options.max_scan_ms = -1.0;
  options.min_pose_particles = 10;
  EXPECT_FALSE(options.Validate().ok());
  options.max_scan_ms = 0.0;
  options.independent_sighting_m = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace rsp::core
