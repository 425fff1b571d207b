#include "core/sensor/cylinder_extractor.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <limits>
#include <random>

#include "core/common/angle.h"
#include "core/sim/world.h"

namespace rsp::core {
namespace {

// Scans a world from the sensor origin with the default (paper's) laser, with optional noise.
LaserScan ScanOf(const World& world, const LaserOptions& laser, double sigma, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  LaserScan scan;
  scan.time = 1.0;
  scan.angle_min = -0.5 * laser.field_of_view_rad;
  scan.angle_increment = laser.angular_resolution_rad;
  for (int i = 0; i < laser.beam_count; ++i) {
    const double angle = scan.angle_min + i * scan.angle_increment;
    const double range = CastRay(world, {0, 0}, {std::cos(angle), std::sin(angle)}, 4.0);
    scan.ranges.push_back(range < 4.0 && sigma > 0.0 ? range + noise(rng) : range);
  }
  return scan;
}

class CylinderExtractorTest : public ::testing::Test {
 protected:
  std::vector<RangeBearing> Extract(const World& world, double sigma, uint32_t seed = 1) {
    const CylinderExtractor extractor(laser_, options_);
    ObservationSet set;
    EXPECT_TRUE(extractor.Extract(ScanOf(world, laser_, sigma, seed), &set).ok());
    return set.observations;
  }

  LaserOptions laser_;
  CylinderExtractorOptions options_;
};

TEST_F(CylinderExtractorTest, FindsNoiselessCylinderExactly) {
  World world;
  world.cylinders = {{{0.6, 0.3}, 0.05}};
  const auto observations = Extract(world, 0.0);
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].range, std::hypot(0.6, 0.3), 1e-6);
  EXPECT_NEAR(observations[0].bearing, std::atan2(0.3, 0.6), 1e-6);
  EXPECT_NEAR(observations[0].diameter, 0.1, 1e-6);
}

TEST_F(CylinderExtractorTest, CentreErrorWithHokuyoNoiseIsWithinItsCovariance) {
  World world;
  world.cylinders = {{{0.7, -0.2}, 0.05}};
  const Eigen::Vector2d truth(std::hypot(0.7, 0.2), std::atan2(-0.2, 0.7));
  double sum_d2 = 0.0;
  const int trials = 1000;
  for (int seed = 1; seed <= trials; ++seed) {
    const auto observations = Extract(world, 0.01, seed);
    ASSERT_EQ(observations.size(), 1u) << "seed " << seed;
    const Eigen::Vector2d error(observations[0].range - truth.x(),
                                observations[0].bearing - truth.y());
    const double d2 = error.dot(observations[0].covariance.inverse() * error);
    EXPECT_LT(d2, 25.0) << "seed " << seed << ": error " << error.transpose();
    sum_d2 += d2;
  }
  std::printf("mean squared Mahalanobis distance %.3f over %d scans\n", sum_d2 / trials, trials);
  // A consistent covariance gives a mean squared Mahalanobis distance near 2 (two dof).
  EXPECT_GT(sum_d2 / trials, 1.0);
  EXPECT_LT(sum_d2 / trials, 3.5);
}

TEST_F(CylinderExtractorTest, RejectsWallsAndBoxes) {
  World world;
  world.walls = {{{0.8, -1.0}, {0.8, 1.0}}};  // A wall across the whole view.
  const double h = 0.15;                      // A 0.3 m box nearer, seen corner first.
  const Eigen::Vector2d c(0.5, 0.4);
  const Eigen::Vector2d corners[] = {c + Eigen::Vector2d(-h, 0), c + Eigen::Vector2d(0, -h),
                                     c + Eigen::Vector2d(h, 0), c + Eigen::Vector2d(0, h)};
  for (int k = 0; k < 4; ++k) world.walls.push_back({corners[k], corners[(k + 1) % 4]});
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    EXPECT_TRUE(Extract(world, 0.01, seed).empty()) << "seed " << seed;
  }
}

TEST_F(CylinderExtractorTest, RejectsCylinderPartlyHiddenBehindAnother) {
  World world;
  world.cylinders = {{{0.4, 0.0}, 0.05}, {{0.8, 0.05}, 0.05}};
  const auto observations = Extract(world, 0.0);
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].range, 0.4, 1e-6);
}

TEST_F(CylinderExtractorTest, IgnoresCylindersBeyondTheUsableRange) {
  World world;
  world.cylinders = {{{1.5, 0.0}, 0.05}, {{0.3, 0.5}, 0.05}};
  const auto observations = Extract(world, 0.0);
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].bearing, std::atan2(0.5, 0.3), 1e-6);
}

TEST_F(CylinderExtractorTest, AFarCylinderOnTwoBeamsIsTakenFromItsSilhouetteOnlyWhenAsked) {
  // 3.5 m away, 2 cm across: the 0.35 deg beams (2.1 cm apart there) hit it once or twice.
  laser_.max_range_m = 4.0;
  World world;
  world.cylinders = {{{3.5, 0.0}, 0.01}};
  options_.min_diameter_m = 0.005;
  EXPECT_TRUE(Extract(world, 0.0).empty()) << "too few beams for a circle fit";
  options_.silhouette_min_points = 1;
  const auto observations = Extract(world, 0.0);
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].range, 3.5, 0.02);
  EXPECT_NEAR(observations[0].bearing, 0.0, laser_.angular_resolution_rad);
  // The covariance owns up to the beam width: the error is within 3 sigma.
  EXPECT_LT(std::abs(observations[0].range - 3.5),
            3.0 * std::sqrt(observations[0].covariance(0, 0)));
  EXPECT_LT(std::abs(observations[0].bearing), 3.0 * std::sqrt(observations[0].covariance(1, 1)));
}

TEST_F(CylinderExtractorTest, RejectsTooLargeAndTooSmallCylinders) {
  World world;
  world.cylinders = {{{0.6, 0.3}, 0.25}, {{0.5, -0.4}, 0.01}};
  EXPECT_TRUE(Extract(world, 0.0).empty());
}

TEST_F(CylinderExtractorTest, RejectsNanRangesWithTheirIndex) {
  const CylinderExtractor extractor(laser_, options_);
  LaserScan scan = ScanOf({}, laser_, 0.0, 1);
  scan.ranges[17] = std::numeric_limits<double>::quiet_NaN();
  ObservationSet set;
  const Status status = extractor.Extract(scan, &set);
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("17"), std::string::npos);
}

TEST_F(CylinderExtractorTest, TreatsInfinityAsNoReturn) {
  const CylinderExtractor extractor(laser_, options_);
  LaserScan scan = ScanOf({}, laser_, 0.0, 1);
  for (double& range : scan.ranges) range = std::numeric_limits<double>::infinity();
  ObservationSet set;
  EXPECT_TRUE(extractor.Extract(scan, &set).ok());
  EXPECT_TRUE(set.observations.empty());
}

TEST_F(CylinderExtractorTest, RejectsScanOfTheWrongGeometry) {
  const CylinderExtractor extractor(laser_, options_);
  LaserScan scan = ScanOf({}, laser_, 0.0, 1);
  scan.ranges.pop_back();
  ObservationSet set;
  EXPECT_EQ(extractor.Extract(scan, &set).code(), StatusCode::kInvalidArgument);
  scan = ScanOf({}, laser_, 0.0, 1);
  scan.angle_increment *= 2.0;
  EXPECT_EQ(extractor.Extract(scan, &set).code(), StatusCode::kInvalidArgument);
}

// Victoria Park's SICK: 361 beams of 0.5 deg over 180 deg, 40 m usable; every beam "no return"
// unless set.
class OutdoorScanTest : public ::testing::Test {
 protected:
  OutdoorScanTest() {
    laser_.beam_count = 361;
    laser_.field_of_view_rad = kPi;
    laser_.angular_resolution_rad = kPi / 360.0;
    laser_.max_range_m = 40.0;
    laser_.range_sigma_m = 0.05;
    options_.segment_jump_m = 0.5;
    options_.min_points = 3;
    options_.min_diameter_m = 0.05;
    options_.max_diameter_m = 1.5;
    options_.silhouette_min_points = 1;
    scan_.time = 1.0;
    scan_.angle_min = -kPi / 2.0;
    scan_.angle_increment = laser_.angular_resolution_rad;
    scan_.ranges.assign(361, std::numeric_limits<double>::infinity());
  }

  std::vector<RangeBearing> Extract() const {
    const CylinderExtractor extractor(laser_, options_);
    ObservationSet set;
    EXPECT_TRUE(extractor.Extract(scan_, &set).ok());
    return set.observations;
  }

  LaserOptions laser_;
  CylinderExtractorOptions options_;
  LaserScan scan_;
};

TEST_F(OutdoorScanTest, AFenceSeenThroughGapsIsNotARowOfPostsWhenGapsAreBridged) {
  // 30 beams of fence at 25 m (6.5 m long), with returns missing as in Victoria Park's scans.
  for (int k = 100; k < 130; ++k) {
    if (k % 3 != 2 && k % 7 != 0) scan_.ranges[k] = 25.0 - 0.02 * (k - 100);
  }
  scan_.ranges[200] = scan_.ranges[201] = 20.0;  // A lone post, clear of everything.
  // A post 4.5 m in front of the fence's end, three beams on: too far in range to be bridged.
  scan_.ranges[133] = scan_.ranges[134] = 20.0;
  EXPECT_GT(Extract().size(), 4u) << "every piece between gaps looks like a thin post";
  options_.bridge_gap_beams = 3;
  const auto observations = Extract();
  ASSERT_EQ(observations.size(), 2u);
  EXPECT_NEAR(observations[0].bearing, scan_.angle_min + 133.5 * scan_.angle_increment, 1e-9);
  EXPECT_NEAR(observations[1].bearing, scan_.angle_min + 200.5 * scan_.angle_increment, 1e-9);
  options_.bridge_jump_m = 5.0;  // Now the post is taken as part of the fence.
  EXPECT_EQ(Extract().size(), 1u);
}

TEST_F(OutdoorScanTest, ATrunkWithABushJustBehindIsNotTakenWhenAskedForABackgroundGap) {
  scan_.ranges[150] = scan_.ranges[151] = 20.0;            // Trunk (0.35 m: its silhouette).
  for (int k = 140; k < 150; ++k) scan_.ranges[k] = 21.0;  // Bush 1 m behind its left edge.
  scan_.ranges[250] = scan_.ranges[251] = 15.0;            // Trunk with open ground around.
  for (int k = 240; k < 250; ++k) scan_.ranges[k] = 30.0;  // Far trees behind it.
  EXPECT_EQ(Extract().size(), 2u);
  options_.min_background_gap_m = 3.0;
  const auto observations = Extract();
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].range, 15.0, 0.3);
  options_.min_background_gap_m = -1.0;
  EXPECT_NE(options_.Validate().message().find("cylinders.min_background_gap_m"),
            std::string::npos);
  options_.min_background_gap_m = 0.0;
  options_.bridge_gap_beams = -1;
  EXPECT_NE(options_.Validate().message().find("cylinders.bridge_gap_beams"), std::string::npos);
  options_.bridge_gap_beams = 0;
  options_.bridge_jump_m = 0.0;
  EXPECT_NE(options_.Validate().message().find("cylinders.bridge_jump_m"), std::string::npos);
}

TEST_F(OutdoorScanTest, ATwoBeamSilhouetteDeeperThanItsRadiusIsNotATrunk) {
  scan_.ranges[100] = 20.0;  // 0.35 m across at 20 m: at most 0.17 m deep.
  scan_.ranges[101] = 20.1;
  scan_.ranges[200] = 20.0;
  scan_.ranges[201] = 20.3;  // Two things, or a board seen edge on.
  const auto observations = Extract();
  ASSERT_EQ(observations.size(), 1u);
  EXPECT_NEAR(observations[0].bearing, scan_.angle_min + 100.5 * scan_.angle_increment, 1e-9);
}

TEST(CircleFitTest, RecoversCircleFromArc) {
  std::vector<Eigen::Vector2d> points;
  for (double a = 2.0; a <= 4.2; a += 0.1) {
    points.emplace_back(1.0 + 0.2 * std::cos(a), 0.5 + 0.2 * std::sin(a));
  }
  const auto fit = FitCircle(points, 0.01, 20);
  ASSERT_TRUE(fit.has_value());
  EXPECT_NEAR(fit->center.x(), 1.0, 1e-6);
  EXPECT_NEAR(fit->center.y(), 0.5, 1e-6);
  EXPECT_NEAR(fit->radius, 0.2, 1e-6);
  EXPECT_LT(fit->rms_residual, 1e-6);
}

TEST(LaserOptionsTest, ValidateNamesTheBadField) {
  LaserOptions laser;
  laser.max_range_m = 0.0;
  EXPECT_NE(laser.Validate().message().find("laser.max_range_m"), std::string::npos);
  laser = {};
  laser.beam_count = 100;
  EXPECT_NE(laser.Validate().message().find("laser.beam_count"), std::string::npos);
  CylinderExtractorOptions extractor;
  extractor.max_diameter_m = 0.01;
  EXPECT_NE(extractor.Validate().message().find("cylinders.max_diameter_m"), std::string::npos);
}

}  // namespace
}  // namespace rsp::core
