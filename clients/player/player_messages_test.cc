#include "clients/player/player_messages.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstring>

#include "clients/player/xdr.h"

namespace rsp::clients {
namespace {

std::vector<uint8_t> Hex(const std::string& text) {
  std::vector<uint8_t> bytes;
  std::string digits;
  for (const char c : text) {
    if (std::isxdigit(static_cast<unsigned char>(c))) digits.push_back(c);
  }
  for (size_t k = 0; k + 1 < digits.size(); k += 2) {
    bytes.push_back(static_cast<uint8_t>(std::stoi(digits.substr(k, 2), nullptr, 16)));
  }
  return bytes;
}

// The position2d DATA_STATE captured from a real Player 3.1 server (PROTOCOL.md).
TEST(PlayerMessagesTest, DecodesTheRealServersPosition2dHeader) {
  const auto bytes = Hex(
      "0100007f 00001a09 00000004 00000000 00000001 00000001 41d954fc 40000000 00000000 00000034");
  ASSERT_EQ(bytes.size(), kHeaderSize);
  MessageHeader header;
  ASSERT_TRUE(DecodeHeader(bytes.data(), &header).ok());
  EXPECT_EQ(header.address.host, 16777343u);
  EXPECT_EQ(header.address.robot, 6665u);
  EXPECT_EQ(header.address.interface, kInterfacePosition2d);
  EXPECT_EQ(header.address.index, 0);
  EXPECT_EQ(header.type, kData);
  EXPECT_EQ(header.subtype, kPosition2dDataState);
  EXPECT_DOUBLE_EQ(header.timestamp, 1700000000.0);  // The log's time, replayed.
  EXPECT_EQ(header.size, 52u);
  const auto encoded = EncodeHeader(header);
  EXPECT_EQ(std::vector<uint8_t>(encoded.begin(), encoded.end()), bytes);
}

TEST(PlayerMessagesTest, DecodesTheRealServersPosition2dPayload) {
  auto bytes = Hex("c0080000 00000000 3fc99999 9999999a 00000000 00000000 3fe00000 00000000");
  bytes.resize(52, 0);  // vy, vyaw = 0, stall = 0 (the capture shows the start only).
  Position2dState state;
  ASSERT_TRUE(DecodePosition2dState(bytes, &state).ok());
  EXPECT_DOUBLE_EQ(state.x, -3.0);
  EXPECT_DOUBLE_EQ(state.y, 0.2);
  EXPECT_DOUBLE_EQ(state.yaw, 0.0);
  EXPECT_DOUBLE_EQ(state.vx, 0.5);
  EXPECT_FALSE(state.stall);
  EXPECT_EQ(EncodePosition2dState(state), bytes);
  bytes.pop_back();
  EXPECT_EQ(DecodePosition2dState(bytes, &state).code(), core::StatusCode::kInvalidArgument);
}

TEST(PlayerMessagesTest, LaserScanMatchesTheRealServersLayoutAndSize) {
  LaserScanData scan;
  // The values the capture's readlog replayed: the log's decimals, as floats.
  scan.min_angle = -1.5708f;
  scan.max_angle = 1.5708f;
  scan.resolution = 0.01745329f;
  scan.max_range = 8.0f;
  scan.ranges.assign(181, 3.2f);
  scan.intensity.assign(181, 1);
  scan.id = 7;
  const auto bytes = EncodeLaserScan(scan);
  EXPECT_EQ(bytes.size(), 944u);  // 36 + 4 N + pad4(N) for 181 beams.
  const auto start = Hex("bfc90ff9 3fc90ff9 3c8efa34 41000000 000000b5 000000b5 404ccccd");
  EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.begin() + start.size()), start);
  LaserScanData decoded;
  ASSERT_TRUE(DecodeLaserScan(bytes, &decoded).ok());
  EXPECT_EQ(decoded.ranges, scan.ranges);
  EXPECT_EQ(decoded.intensity, scan.intensity);
  EXPECT_EQ(decoded.id, 7u);
  EXPECT_FLOAT_EQ(decoded.max_range, 8.0f);
}

TEST(PlayerMessagesTest, RejectsTruncatedAndInconsistentScans) {
  LaserScanData scan;
  scan.ranges.assign(10, 1.0f);
  auto bytes = EncodeLaserScan(scan);
  LaserScanData decoded;
  auto truncated = bytes;
  truncated.resize(bytes.size() - 8);
  EXPECT_FALSE(DecodeLaserScan(truncated, &decoded).ok());
  bytes[23] = 11;  // The second copy of ranges_count disagrees with the first.
  EXPECT_FALSE(DecodeLaserScan(bytes, &decoded).ok());
}

TEST(PlayerMessagesTest, SubscribeRequestIs28BytesAndTheReplyNamesTheDriver) {
  DeviceRequest request;
  request.address.interface = kInterfaceLaser;
  request.access = kAccessOpen;
  const auto bytes = EncodeDeviceRequest(request);
  EXPECT_EQ(bytes.size(), 28u);
  DeviceRequest reply = request;
  reply.driver_name = "readlog";
  const auto reply_bytes = EncodeDeviceRequest(reply);
  EXPECT_EQ(reply_bytes.size(), 36u);
  DeviceRequest decoded;
  ASSERT_TRUE(DecodeDeviceRequest(reply_bytes, &decoded).ok());
  EXPECT_EQ(decoded.driver_name, "readlog");
  EXPECT_EQ(decoded.address.interface, kInterfaceLaser);
  EXPECT_EQ(decoded.access, kAccessOpen);
}

TEST(PlayerMessagesTest, GeometryRoundTripsIn72Bytes) {
  Geometry geometry;
  geometry.pose = {0.1, 0.0, 0.2, 0.0, 0.0, 0.0};
  geometry.size = {0.15, 0.15, 0.1};
  const auto bytes = EncodeGeometry(geometry);
  EXPECT_EQ(bytes.size(), 72u);
  Geometry decoded;
  ASSERT_TRUE(DecodeGeometry(bytes, &decoded).ok());
  EXPECT_EQ(decoded.pose, geometry.pose);
  EXPECT_EQ(decoded.size, geometry.size);
}

TEST(PlayerMessagesTest, RangerRangesAreCountedDoubles) {
  const std::vector<double> ranges = {0.5, 1.25, 7.75};
  const std::vector<uint8_t> bytes = EncodeRangerRanges(ranges);
  ASSERT_EQ(bytes.size(), 4u + 4u + 3u * 8u);  // ranges_count, again, then the doubles.
  EXPECT_EQ(bytes[3], 3);
  EXPECT_EQ(bytes[7], 3);
  std::vector<double> decoded;
  ASSERT_TRUE(DecodeRangerRanges(bytes, &decoded).ok());
  EXPECT_EQ(decoded, ranges);
  std::vector<uint8_t> truncated(bytes.begin(), bytes.end() - 8);
  EXPECT_EQ(DecodeRangerRanges(truncated, &decoded).code(), core::StatusCode::kInvalidArgument);
  std::vector<uint8_t> inconsistent = bytes;
  inconsistent[7] = 2;  // The two counts disagree.
  EXPECT_FALSE(DecodeRangerRanges(inconsistent, &decoded).ok());
}

TEST(PlayerMessagesTest, RangerConfigDecodesWithAndWithoutMinRange) {
  const RangerConfig config{-1.5, 1.5, 0.01, 0.02, 5.6, 0.001, 10.0};
  std::vector<uint8_t> seven = EncodeRangerConfig(config);
  ASSERT_EQ(seven.size(), 56u);
  RangerConfig decoded;
  ASSERT_TRUE(DecodeRangerConfig(seven, &decoded).ok());
  EXPECT_EQ(decoded.min_range, 0.02);
  EXPECT_EQ(decoded.max_range, 5.6);
  EXPECT_EQ(decoded.frequency, 10.0);
  // Older Player: no min_range field, 6 doubles.
  XdrWriter six;
  for (const double value : {-1.5, 1.5, 0.01, 5.6, 0.001, 10.0}) six.F64(value);
  ASSERT_TRUE(DecodeRangerConfig(six.bytes(), &decoded).ok());
  EXPECT_EQ(decoded.min_range, 0.0);
  EXPECT_EQ(decoded.max_range, 5.6);
  EXPECT_EQ(decoded.angular_res, 0.01);
  const core::Status bad = DecodeRangerConfig(std::vector<uint8_t>(40), &decoded);
  EXPECT_NE(bad.message().find("40 bytes"), std::string::npos) << bad.message();
}

TEST(PlayerMessagesTest, RangerGeometrySkipsItsElementArrays) {
  Geometry geometry;
  geometry.pose = {0.1, -0.02, 0.2, 0.0, 0.0, 0.05};
  geometry.size = {0.05, 0.05, 0.07};
  XdrWriter w;
  for (const double value : geometry.pose) w.F64(value);
  for (const double value : geometry.size) w.F64(value);
  w.U32(1);
  w.U32(1);
  for (int k = 0; k < 6; ++k) w.F64(0.5);  // One element pose.
  w.U32(1);
  w.U32(1);
  for (int k = 0; k < 3; ++k) w.F64(0.25);  // One element size.
  Geometry decoded;
  ASSERT_TRUE(DecodeRangerGeometry(w.bytes(), &decoded).ok());
  EXPECT_EQ(decoded.pose, geometry.pose);
  EXPECT_EQ(decoded.size, geometry.size);
  ASSERT_TRUE(DecodeRangerGeometry(EncodeRangerGeometry(geometry), &decoded).ok());
  EXPECT_EQ(decoded.pose, geometry.pose);
  std::vector<uint8_t> short_elements(w.bytes().begin(), w.bytes().end() - 8);
  EXPECT_FALSE(DecodeRangerGeometry(short_elements, &decoded).ok());
}

TEST(PlayerMessagesTest, BannerIsCheckedByItsPrefixOnly) {
  const auto banner = MakeBanner("3.1.1-dev");
  std::string version;
  ASSERT_TRUE(CheckBanner(banner.data(), &version).ok());
  EXPECT_EQ(version, "3.1.1-dev");
  std::array<uint8_t, kBannerSize> other = {};
  std::memcpy(other.data(), "HTTP/1.1 400 Bad Request", 24);
  EXPECT_FALSE(CheckBanner(other.data(), &version).ok());
}

TEST(XdrTest, PadsEveryItemToFourBytes) {
  XdrWriter w;
  const uint8_t three[] = {1, 2, 3};
  w.Opaque(three, 3);
  w.F64(1.0);
  EXPECT_EQ(w.bytes(), Hex("00000003 01020300 3ff00000 00000000"));
  XdrReader r(w.bytes().data(), w.bytes().size());
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(r.Opaque(16, &bytes));
  EXPECT_EQ(bytes, std::vector<uint8_t>({1, 2, 3}));
  double value = 0.0;
  ASSERT_TRUE(r.F64(&value));
  EXPECT_EQ(value, 1.0);
  EXPECT_FALSE(r.F64(&value));
}

}  // namespace
}  // namespace rsp::clients
