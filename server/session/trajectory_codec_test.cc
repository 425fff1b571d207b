#include "server/session/trajectory_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace rsp::server {
namespace {

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(a)) == 0; }

void ExpectRoundTrip(const std::deque<TimedPose>& trajectory) {
  core::StateWriter out;
  PutTrajectory(trajectory, &out);
  out.Put<uint32_t>(7);  // What follows must still read.
  const std::string bytes = out.Take();
  core::StateReader in(bytes);
  std::deque<TimedPose> back;
  ASSERT_TRUE(GetTrajectory(&in, &back));
  uint32_t after = 0;
  ASSERT_TRUE(in.Get(&after));
  EXPECT_EQ(after, 7u);
  EXPECT_TRUE(in.done());
  ASSERT_EQ(back.size(), trajectory.size());
  for (size_t k = 0; k < back.size(); ++k) {
    EXPECT_TRUE(SameBits(back[k].robot_time, trajectory[k].robot_time)) << k;
    EXPECT_TRUE(SameBits(back[k].pose.x, trajectory[k].pose.x)) << k;
    EXPECT_TRUE(SameBits(back[k].pose.y, trajectory[k].pose.y)) << k;
    EXPECT_TRUE(SameBits(back[k].pose.theta, trajectory[k].pose.theta)) << k;
    EXPECT_EQ(back[k].robot_id, trajectory[k].robot_id) << k;
  }
}

// A robot driving a circle at 100 Hz, with noise in its low bits and a correction every 10
// poses: bit for bit back, in far fewer bytes than the 36 a pose takes in memory.
TEST(TrajectoryCodecTest, ADrivenTrajectoryComesBackBitForBitAndSmaller) {
  std::mt19937_64 random(3);
  std::normal_distribution<double> noise(0.0, 1e-9), jump(0.0, 0.02);
  std::deque<TimedPose> trajectory;
  double x = 2.0, y = -1.0, theta = 0.0;
  for (int k = 0; k < 20000; ++k) {
    theta += 0.002;
    x += 0.01 * std::cos(theta) + noise(random);
    y += 0.01 * std::sin(theta) + noise(random);
    if (k % 10 == 9) x += jump(random);
    trajectory.push_back({k * 0.01, {x, y, std::remainder(theta, 2 * M_PI)}, k % 3});
  }
  ExpectRoundTrip(trajectory);
  core::StateWriter out;
  PutTrajectory(trajectory, &out);
  EXPECT_LT(out.bytes().size(), 20000u * 24) << "a third smaller at least, before zstd";
}

TEST(TrajectoryCodecTest, ValuesAnyBitsCanHoldComeBackExactly) {
  const double inf = std::numeric_limits<double>::infinity();
  ExpectRoundTrip({});
  ExpectRoundTrip({{-0.0, {std::nan(""), inf, -inf}, -1},
                   {1e308, {-1e-308, 5e-324, 0.0}, 2147483647},
                   {-1e308, {1.0, -1.0, 3.14}, -2147483647 - 1},
                   {0.01, {0.0, 0.0, 0.0}, 0}});
}

TEST(TrajectoryCodecTest, ShortOrOversizedBytesAreRefused) {
  core::StateWriter out;
  PutTrajectory({{0.0, {1.0, 2.0, 3.0}, 0}, {0.01, {1.5, 2.0, 3.0}, 0}}, &out);
  const std::string bytes = out.Take();
  std::deque<TimedPose> back;
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    const std::string shorter = bytes.substr(0, cut);
    core::StateReader in(shorter);
    EXPECT_FALSE(GetTrajectory(&in, &back)) << cut;
  }
  core::StateWriter huge;
  huge.Put<uint64_t>(uint64_t{1} << 60);  // More poses than bytes to hold them.
  const std::string claimed = huge.Take();
  core::StateReader in(claimed);
  EXPECT_FALSE(GetTrajectory(&in, &back));
}

}  // namespace
}  // namespace rsp::server
