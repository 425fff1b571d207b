#include "core/sensor/reflector_extractor.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/sensor/extractors.h"

namespace rsp::core {
namespace {

// A Hokuyo-like laser and a scan of a wall at 3 m with bright patches where beacons are.
class ReflectorExtractorTest : public ::testing::Test {
 protected:
  ReflectorExtractorTest() {
    laser_.max_range_m = 10.0;
    scan_.angle_min = -laser_.field_of_view_rad / 2.0;
    scan_.angle_increment = laser_.angular_resolution_rad;
    scan_.ranges.assign(laser_.beam_count, 3.0);
    scan_.intensities.assign(laser_.beam_count, 0.0);
  }

  // A beacon of `beams` bright returns centred on beam `centre`, at `range`.
  void AddBeacon(int centre, int beams, double range) {
    for (int k = centre - beams / 2; k < centre - beams / 2 + beams; ++k) {
      scan_.ranges[k] = range;
      scan_.intensities[k] = 2.0;
    }
  }

  // A post of `radius` centred at `distance`, bearing 0, in front of the wall; `bright`: its
  // returns read as a reflector's.
  void AddPost(double radius, double distance, bool bright) {
    for (int k = 0; k < laser_.beam_count; ++k) {
      const double b = distance * std::cos(Bearing(k));
      const double discriminant = b * b - (distance * distance - radius * radius);
      if (discriminant < 0.0) continue;
      scan_.ranges[k] = b - std::sqrt(discriminant);
      if (bright) scan_.intensities[k] = 2.0;
    }
  }

  double Bearing(double beam) const { return scan_.angle_min + beam * scan_.angle_increment; }

  LaserOptions laser_;
  ReflectorExtractorOptions options_;
  LaserScan scan_;
};

TEST_F(ReflectorExtractorTest, EachBrightClusterIsOneBeaconAtItsMeanRangeAndBearing) {
  AddBeacon(100, 5, 2.0);
  AddBeacon(300, 3, 1.5);
  options_.reflector_radius_m = 0.02;
  const ReflectorExtractor extractor(laser_, options_);
  ObservationSet set;
  ASSERT_TRUE(extractor.Extract(scan_, &set).ok());
  ASSERT_EQ(set.observations.size(), 2u);
  EXPECT_NEAR(set.observations[0].range, 2.02, 1e-12);
  EXPECT_NEAR(set.observations[0].bearing, Bearing(100), 1e-12);
  EXPECT_NEAR(set.observations[1].range, 1.52, 1e-12);
  EXPECT_NEAR(set.observations[1].bearing, Bearing(300), 1e-12);
  // More beams on a beacon: a tighter estimate.
  EXPECT_LT(set.observations[0].covariance(0, 0), set.observations[1].covariance(0, 0));
  EXPECT_LT(set.observations[0].covariance(1, 1), set.observations[1].covariance(1, 1));
}

TEST_F(ReflectorExtractorTest, DimReturnsWideClustersAndRangeStepsAreNotOneBeacon) {
  AddBeacon(100, 60, 2.0);  // 60 beams at 2 m: about 0.7 m wide, a reflective wall.
  AddBeacon(300, 4, 2.0);
  scan_.ranges[301] = 2.5;  // A step inside the cluster: two objects.
  options_.min_points = 2;
  const ReflectorExtractor extractor(laser_, options_);
  ObservationSet set;
  ASSERT_TRUE(extractor.Extract(scan_, &set).ok());
  ASSERT_EQ(set.observations.size(), 1u);  // 298-300 only; 301 alone is below min_points.
  EXPECT_NEAR(set.observations[0].bearing, Bearing(299), 1e-12);
}

TEST_F(ReflectorExtractorTest, ClustersThatMayBeCutShortAreDropped) {
  AddBeacon(1, 3, 2.0);    // At the scan's edge.
  AddBeacon(100, 3, 2.0);  // Beside a nearer return.
  scan_.ranges[98] = 1.0;
  AddBeacon(300, 3, 9.95);  // Running on past the usable range (10 m).
  scan_.ranges[302] = 10.05;
  AddBeacon(400, 3, 2.0);  // Clear.
  const ReflectorExtractor extractor(laser_, options_);
  ObservationSet set;
  ASSERT_TRUE(extractor.Extract(scan_, &set).ok());
  ASSERT_EQ(set.observations.size(), 1u);
  EXPECT_NEAR(set.observations[0].bearing, Bearing(400), 1e-12);
  options_.reject_cut = false;
  ASSERT_TRUE(ReflectorExtractor(laser_, options_).Extract(scan_, &set).ok());
  EXPECT_EQ(set.observations.size(), 4u);
}

TEST_F(ReflectorExtractorTest, ScansWithoutIntensitiesOrWithBadOnesAreRejected) {
  const ReflectorExtractor extractor(laser_, options_);
  ObservationSet set;
  scan_.intensities.clear();
  EXPECT_EQ(extractor.Extract(scan_, &set).code(), StatusCode::kInvalidArgument);
  scan_.intensities.assign(laser_.beam_count - 1, 0.0);
  EXPECT_EQ(extractor.Extract(scan_, &set).code(), StatusCode::kInvalidArgument);
  scan_.intensities.assign(laser_.beam_count, 0.0);
  scan_.intensities[5] = std::nan("");
  EXPECT_EQ(extractor.Extract(scan_, &set).code(), StatusCode::kInvalidArgument);
}

TEST_F(ReflectorExtractorTest, OptionsAreValidatedByName) {
  options_.max_width_m = 0.0;
  EXPECT_NE(options_.Validate().message().find("reflectors.max_width_m"), std::string::npos);
  options_ = {};
  options_.min_points = 0;
  EXPECT_NE(options_.Validate().message().find("reflectors.min_points"), std::string::npos);
}

// Cylinders and reflectors in one session: both detectors' observations, in config order.
TEST_F(ReflectorExtractorTest, RunsTogetherWithTheCylinderExtractor) {
  AddBeacon(400, 3, 0.6);
  const double distance = 0.5;
  AddPost(0.05, distance, /*bright=*/false);  // A 0.1 m post at 0.5 m: a dim cylinder.
  const std::vector<ExtractorOptions> both = {CylinderExtractorOptions{}, options_};
  const auto extractor = MakeFeatureExtractor(laser_, both, 0.3);
  ObservationSet set;
  ASSERT_TRUE(extractor->Extract(scan_, &set).ok());
  ASSERT_EQ(set.observations.size(), 2u);
  EXPECT_NEAR(set.observations[0].range, distance, 0.01);  // The cylinder first.
  EXPECT_NEAR(set.observations[0].bearing, 0.0, 0.01);
  EXPECT_NEAR(set.observations[1].bearing, Bearing(400), 1e-12);
  const auto reflectors_only =
      MakeFeatureExtractor(laser_, std::vector<ExtractorOptions>{options_}, 0.3);
  ASSERT_TRUE(reflectors_only->Extract(scan_, &set).ok());
  EXPECT_EQ(set.observations.size(), 1u);
}

// A reflective post is a cylinder and a reflector at once: one observation per scan, with the
// cylinder's diameter, and the fusion counted; a beacon elsewhere stays its own.
TEST_F(ReflectorExtractorTest, APostThatIsACylinderAndAReflectorIsObservedOnce) {
  AddBeacon(400, 3, 0.6);
  const double radius = 0.05, distance = 0.5;
  AddPost(radius, distance, /*bright=*/true);  // Retro-reflective tape on the post.
  const std::vector<ExtractorOptions> both = {CylinderExtractorOptions{}, options_};
  ObservationSet unfused;
  ASSERT_TRUE(MakeFeatureExtractor(laser_, both, 0.0)->Extract(scan_, &unfused).ok());
  ASSERT_EQ(unfused.observations.size(), 3u) << "the post twice, and the beacon";
  EXPECT_EQ(unfused.fused_detections, 0);

  ObservationSet set;
  ASSERT_TRUE(MakeFeatureExtractor(laser_, both, 0.3)->Extract(scan_, &set).ok());
  ASSERT_EQ(set.observations.size(), 2u);
  EXPECT_EQ(set.fused_detections, 1);
  EXPECT_NEAR(set.observations[0].range, distance, 0.02);
  EXPECT_NEAR(set.observations[0].bearing, 0.0, 0.01);
  EXPECT_NEAR(set.observations[0].diameter, 2.0 * radius, 0.02);  // The cylinder's.
  EXPECT_NEAR(set.observations[1].bearing, Bearing(400), 1e-12);  // The beacon, apart.
  // The cylinder's fit is kept (the earlier extractor), not the reflector's surface estimate.
  EXPECT_EQ(set.observations[0].range, unfused.observations[0].range);
  EXPECT_LT(unfused.observations[1].range, distance - 0.02);
}

}  // namespace
}  // namespace rsp::core
