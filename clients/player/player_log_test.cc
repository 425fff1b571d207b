#include "clients/player/player_log.h"

#include <gtest/gtest.h>

#include <sstream>

namespace rsp::clients {
namespace {

// The example lines of ../shared/player/PROTOCOL.md (file version 0.3.0), laser cut to 3 beams.
constexpr char kExample[] =
    "## Player version 3.1.1-dev\n"
    "## File version 0.3.0\n"
    "1700000000.000 16777343 6665 position2d 00 004 001 +00.000 +00.000 +0.000 +00.500 +00.400\n"
    "1700000000.000 16777343 6665 laser 00 004 001  +0.100  +0.000   0.000   0.150   0.150\n"
    "1700000000.000 16777343 6665 position2d 00 001 001 -03.000 +00.200 +0.000 +00.500 +00.000 "
    "+00.100 0\n"
    "1700000000.050 16777343 6665 laser 00 001 001 0000 -1.5708 +1.5708 +1.57080000 +8.0000 0003 "
    "3.200  1 3.100  0 8.000  0\n";

TEST(PlayerLogTest, ReadsTheProtocolPagesExample) {
  std::istringstream in(kExample);
  PlayerLogReader reader(&in);
  std::vector<LogEntry> entries;
  while (auto entry = reader.Next()) entries.push_back(*entry);
  ASSERT_TRUE(reader.status().ok()) << reader.status().message();
  EXPECT_EQ(reader.player_version(), "3.1.1-dev");
  ASSERT_EQ(entries.size(), 4u);

  const auto& base = std::get<Geometry>(entries[0].payload);
  EXPECT_DOUBLE_EQ(base.size[1], 0.5);  // Length.
  EXPECT_DOUBLE_EQ(base.size[0], 0.4);  // Width.
  const auto& laser_mount = std::get<Geometry>(entries[1].payload);
  EXPECT_DOUBLE_EQ(laser_mount.pose[0], 0.1);
  EXPECT_EQ(entries[1].address.interface, kInterfaceLaser);

  const auto& odometry = std::get<Position2dState>(entries[2].payload);
  EXPECT_DOUBLE_EQ(odometry.x, -3.0);
  EXPECT_DOUBLE_EQ(odometry.y, 0.2);
  EXPECT_DOUBLE_EQ(odometry.vx, 0.5);
  EXPECT_DOUBLE_EQ(odometry.vyaw, 0.1);
  EXPECT_EQ(entries[2].address.robot, 6665u);
  EXPECT_EQ(entries[2].address.host, 16777343u);

  const auto& scan = std::get<LaserScanData>(entries[3].payload);
  EXPECT_DOUBLE_EQ(entries[3].time, 1700000000.05);
  EXPECT_FLOAT_EQ(scan.min_angle, -1.5708f);
  EXPECT_FLOAT_EQ(scan.max_range, 8.0f);
  EXPECT_EQ(scan.ranges, (std::vector<float>{3.2f, 3.1f, 8.0f}));
  EXPECT_EQ(scan.intensity, (std::vector<uint8_t>{1, 0, 0}));
}

TEST(PlayerLogTest, WriterOutputReadsBackTheSame) {
  std::ostringstream out;
  PlayerLogWriter writer(&out, "3.1.1-dev");
  LogEntry odometry;
  odometry.time = 1700000000.01;
  odometry.address = {16777343, 6665, kInterfacePosition2d, 0};
  odometry.type = kData;
  odometry.subtype = kPosition2dDataState;
  odometry.payload = Position2dState{1.25, -0.5, 0.75, 0.2, 0.0, 0.05, false};
  LogEntry scan = odometry;
  scan.address.interface = kInterfaceLaser;
  scan.subtype = kLaserDataScanPose;
  LaserScanWithPose with_pose;
  with_pose.scan.id = 42;
  with_pose.scan.min_angle = -1.5f;
  with_pose.scan.max_angle = 1.5f;
  with_pose.scan.resolution = 1.5f;
  with_pose.scan.max_range = 4.0f;
  with_pose.scan.ranges = {0.5f, 1.25f, 4.0f};
  with_pose.scan.intensity = {0, 1, 0};
  with_pose.x = 1.25;
  with_pose.yaw = 0.75;
  scan.payload = with_pose;
  writer.Write(odometry);
  writer.Write(scan);

  std::istringstream in(out.str());
  PlayerLogReader reader(&in);
  const auto first = reader.Next(), second = reader.Next();
  ASSERT_TRUE(first && second) << reader.status().message();
  EXPECT_FALSE(reader.Next());
  EXPECT_DOUBLE_EQ(std::get<Position2dState>(first->payload).yaw, 0.75);
  EXPECT_NEAR(first->time, 1700000000.01, 1e-6);
  const auto& read_scan = std::get<LaserScanWithPose>(second->payload);
  EXPECT_EQ(read_scan.scan.ranges, with_pose.scan.ranges);
  EXPECT_EQ(read_scan.scan.id, 42u);
  EXPECT_DOUBLE_EQ(read_scan.x, 1.25);
}

TEST(PlayerLogTest, MalformedLinesAndOldVersionsAreReportedWithTheirLine) {
  std::istringstream bad_line("## File version 0.3.0\n1.0 0 6665 position2d 00 001 001 1 2\n");
  PlayerLogReader reader(&bad_line);
  EXPECT_FALSE(reader.Next());
  EXPECT_EQ(reader.status().code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(reader.status().message().find("line 2"), std::string::npos);

  std::istringstream old("## File version 0.1.0\n");
  PlayerLogReader old_reader(&old);
  EXPECT_FALSE(old_reader.Next());
  EXPECT_NE(old_reader.status().message().find("0.1.0"), std::string::npos);
}

// Player's writelog driver ends its header lines with a space (PROTOCOL.md).
TEST(PlayerLogTest, HeaderLinesWithTrailingSpaceAsPlayerWritesThem) {
  std::istringstream in(
      "## Player version 3.0.2 \n## File version 0.3.0 \r\n"
      "1700000000.000 16777343 6665 position2d 00 001 001 -03.000 +00.200 +0.000 +00.500 "
      "+00.000 +00.100 0\n");
  PlayerLogReader reader(&in);
  const auto entry = reader.Next();
  ASSERT_TRUE(entry.has_value()) << reader.status().message();
  EXPECT_EQ(reader.player_version(), "3.0.2");
}

TEST(PlayerLogTest, SkipsInterfacesItDoesNotUse) {
  std::istringstream in(
      "## File version 0.3.0\n"
      "1.0 0 6665 sonar 00 001 001 1 2 3\n"
      "1.1 0 6665 position2d 00 001 001 0 0 0 0 0 0 0\n");
  PlayerLogReader reader(&in);
  ASSERT_TRUE(reader.Next().has_value());
  EXPECT_EQ(reader.lines_skipped(), 1);
}

}  // namespace
}  // namespace rsp::clients
