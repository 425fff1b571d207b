#include "core/filter/noise_distribution.h"

#include <gtest/gtest.h>

#include <cmath>

namespace rsp::core {
namespace {

double SampleVariance(const NoiseDistribution& law, Random* random, int n) {
  double sum2 = 0.0;
  for (int i = 0; i < n; ++i) sum2 += std::pow(law.Sample(*random), 2);
  return sum2 / n;
}

TEST(NoiseDistributionTest, EveryLawDrawsWithUnitVariance) {
  Random random(21);
  for (const auto type : {NoiseDistributionType::kGaussian, NoiseDistributionType::kStudentT}) {
    const auto law = MakeNoiseDistribution({type, 6.0});
    EXPECT_NEAR(SampleVariance(*law, &random, 400000), 1.0, 0.03);
  }
}

TEST(NoiseDistributionTest, DensitiesIntegrateToOneInTwoDimensions) {
  // With S = I the density is radial: integral of p(r^2) 2 pi r dr over r in [0, inf).
  for (const auto type : {NoiseDistributionType::kGaussian, NoiseDistributionType::kStudentT}) {
    const auto law = MakeNoiseDistribution({type, 4.0});
    double integral = 0.0;
    const double dr = 1e-3;
    for (double r = 0.5 * dr; r < 400.0; r += dr) {
      integral += std::exp(law->LogDensity2(r * r, 0.0)) * 2.0 * 3.14159265358979 * r * dr;
    }
    EXPECT_NEAR(integral, 1.0, 2e-3);
  }
}

TEST(NoiseDistributionTest, StudentTHasHeavierTailsAndApproachesTheGaussian) {
  const auto gaussian = MakeNoiseDistribution({NoiseDistributionType::kGaussian, 4.0});
  const auto t4 = MakeNoiseDistribution({NoiseDistributionType::kStudentT, 4.0});
  const auto t1000 = MakeNoiseDistribution({NoiseDistributionType::kStudentT, 1000.0});
  EXPECT_GT(t4->LogDensity2(50.0, 0.0), gaussian->LogDensity2(50.0, 0.0) + 10.0);
  EXPECT_NEAR(t1000->LogDensity2(2.0, 0.3), gaussian->LogDensity2(2.0, 0.3), 1e-2);
}

TEST(NoiseDistributionTest, DegreesOfFreedomMustGiveAFiniteVariance) {
  EXPECT_FALSE(NoiseDistributionOptions({NoiseDistributionType::kStudentT, 2.0}).Validate().ok());
  EXPECT_TRUE(NoiseDistributionOptions({NoiseDistributionType::kStudentT, 2.5}).Validate().ok());
  EXPECT_TRUE(NoiseDistributionOptions({NoiseDistributionType::kGaussian, 0.0}).Validate().ok());
}

}  // namespace
}  // namespace rsp::core
