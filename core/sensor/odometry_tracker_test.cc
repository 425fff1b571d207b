#include "core/sensor/odometry_tracker.h"

#include <gtest/gtest.h>

#include <limits>

namespace rsp::core {
namespace {

TEST(OdometryTrackerTest, FirstPoseGivesNoIncrement) {
  OdometryTracker tracker;
  std::optional<Increment> increment;
  ASSERT_TRUE(tracker.Add({0.0, {1, 2, 0.3}}, &increment).ok());
  EXPECT_FALSE(increment.has_value());
}

TEST(OdometryTrackerTest, IncrementIsMotionInThePreviousFrame) {
  OdometryTracker tracker;
  std::optional<Increment> increment;
  ASSERT_TRUE(tracker.Add({0.0, {1, 1, kPi / 2}}, &increment).ok());
  ASSERT_TRUE(tracker.Add({0.1, {1, 1.05, kPi / 2 + 0.01}}, &increment).ok());
  ASSERT_TRUE(increment.has_value());
  EXPECT_NEAR(increment->distance, 0.05, 1e-12);
  EXPECT_NEAR(increment->dtheta, 0.01, 1e-12);
}

TEST(OdometryTrackerTest, DrivingBackwardsGivesNegativeDistance) {
  const Increment increment = OdometryTracker::Between({0, 0, 0}, {-0.1, 0, 0});
  EXPECT_NEAR(increment.distance, -0.1, 1e-12);
}

TEST(OdometryTrackerTest, HeadingChangeIsWrappedAcrossPi) {
  const Increment increment = OdometryTracker::Between({0, 0, kPi - 0.01}, {0, 0, -kPi + 0.01});
  EXPECT_NEAR(increment.dtheta, 0.02, 1e-12);
}

TEST(OdometryTrackerTest, RejectsTimeGoingBackwardsAndKeepsState) {
  OdometryTracker tracker;
  std::optional<Increment> increment;
  ASSERT_TRUE(tracker.Add({1.0, {0, 0, 0}}, &increment).ok());
  EXPECT_EQ(tracker.Add({0.5, {1, 0, 0}}, &increment).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(tracker.Add({1.0, {1, 0, 0}}, &increment).code(), StatusCode::kFailedPrecondition);
  EXPECT_DOUBLE_EQ(tracker.last()->pose.x, 0.0);
  ASSERT_TRUE(tracker.Add({1.1, {0.02, 0, 0}}, &increment).ok());
  EXPECT_NEAR(increment->distance, 0.02, 1e-12);
}

TEST(OdometryTrackerTest, RejectsNonFinitePose) {
  OdometryTracker tracker;
  std::optional<Increment> increment;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(tracker.Add({0.0, {nan, 0, 0}}, &increment).code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(tracker.last().has_value());
}

}  // namespace
}  // namespace rsp::core
