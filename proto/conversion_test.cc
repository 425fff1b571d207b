#include "proto/conversion.h"

#include <gtest/gtest.h>

namespace rsp::proto {
namespace {

TEST(ConversionTest, ScanWithIntensitiesRoundTrips) {
  core::LaserScan scan;
  scan.time = 12.5;
  scan.angle_min = -1.5;
  scan.angle_increment = 0.25;
  scan.ranges = {1.0, 2.5, 3.0};
  scan.intensities = {0.0, 3.0, 1.0};
  const pb::SensorMessage message = ToProto(7, scan);
  EXPECT_EQ(message.sequence(), 7u);
  const core::LaserScan back = FromProto(message.scan(), message.time());
  EXPECT_EQ(back.time, scan.time);
  EXPECT_EQ(back.angle_min, scan.angle_min);
  EXPECT_EQ(back.ranges, scan.ranges);
  EXPECT_EQ(back.intensities, scan.intensities);
  scan.intensities.clear();
  EXPECT_TRUE(FromProto(ToProto(8, scan).scan(), 0.0).intensities.empty());
}

TEST(ConversionTest, ObservationsTakeTheDefaultCovarianceOrRejectABadOne) {
  core::ObservationSet set;
  set.time = 3.0;
  set.observations.resize(1);
  set.observations[0].range = 2.0;
  set.observations[0].known_id = 4;
  pb::SensorMessage message = ToProto(1, set);
  const Eigen::Matrix2d fallback = Eigen::Vector2d(0.01, 0.0004).asDiagonal();
  message.mutable_observations()->mutable_observations(0)->clear_covariance();
  core::ObservationSet back;
  ASSERT_TRUE(FromProto(message.observations(), 3.0, fallback, &back).ok());
  EXPECT_EQ(back.observations[0].covariance, fallback);
  EXPECT_EQ(back.observations[0].known_id, 4);
  message.mutable_observations()->mutable_observations(0)->add_covariance(1.0);
  EXPECT_EQ(FromProto(message.observations(), 3.0, fallback, &back).code(),
            core::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rsp::proto
