#include "clients/player/data_gaps.h"

#include <gtest/gtest.h>

namespace rsp::clients {
namespace {

TEST(DataGapsTest, CountsWhatTheTimestampsOfASteadyStreamLeaveOut) {
  DataGaps odometry;
  double t = 1000.0;
  for (int k = 0; k < 50; ++k) odometry.Add(t += 0.01);
  EXPECT_EQ(odometry.missing(), 0u);
  odometry.Add(t += 0.01 * 328);  // 327 left out, as one PUSH overflow lost them.
  for (int k = 0; k < 10; ++k) odometry.Add(t += 0.01);
  odometry.Add(t += 0.02);  // One.
  EXPECT_EQ(odometry.missing(), 328u);
  EXPECT_NEAR(odometry.largest_gap_s(), 3.28, 1e-9);
}

TEST(DataGapsTest, JitterIsNotLossAndARestartIsNotCounted) {
  DataGaps odometry;
  double t = 0.0;
  for (int k = 0; k < 200; ++k) odometry.Add(t += 0.008 + 0.004 * ((k * 7919) % 13) / 12.0);
  EXPECT_EQ(odometry.missing(), 0u);
  odometry.Restart();  // A Player reconnect: 5 s went by unseen.
  odometry.Add(t += 5.0);
  odometry.Add(t += 0.01);
  EXPECT_EQ(odometry.missing(), 0u);
}

TEST(DataGapsTest, ScanIdsThatStepByOneCountExactly) {
  DataGaps scans;
  double t = 0.0;
  uint32_t id = 7;
  for (int k = 0; k < 20; ++k) scans.Add(t += 0.1, id++);
  id += 4;  // Four scans lost; their time says so less exactly (a jittery 0.47 s).
  scans.Add(t += 0.47, id++);
  EXPECT_EQ(scans.missing(), 4u);
  // A driver that leaves ids at 0: the timestamps count.
  DataGaps unnumbered;
  t = 0.0;
  for (int k = 0; k < 20; ++k) unnumbered.Add(t += 0.1, 0);
  unnumbered.Add(t += 0.5, 0);
  EXPECT_EQ(unnumbered.missing(), 4u);
}

}  // namespace
}  // namespace rsp::clients
