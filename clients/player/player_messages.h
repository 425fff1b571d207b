#ifndef RSP_CLIENTS_PLAYER_PLAYER_MESSAGES_H_
#define RSP_CLIENTS_PLAYER_PLAYER_MESSAGES_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"

// The Player 2.x/3.x messages the bridge needs, encoded and decoded from the facts in
// ../shared/player/PROTOCOL.md (checked there against a real Player 3.1 server).
namespace rsp::clients {

constexpr size_t kBannerSize = 32;  // "Player v." + version, NUL padded.
constexpr size_t kHeaderSize = 40;
constexpr uint16_t kDefaultPort = 6665;

enum Interface : uint16_t {
  kInterfacePlayer = 1,
  kInterfacePosition2d = 4,
  kInterfaceLaser = 6,
  kInterfaceLog = 45,
  kInterfaceRanger = 62,
};

enum MessageType : uint8_t {
  kData = 1,
  kCommand = 2,
  kRequest = 3,
  kResponseAck = 4,
  kSynch = 5,
  kResponseNack = 6,
};

// Subtypes used here (per interface).
constexpr uint8_t kPlayerRequestDevice = 3;    // Subscribe / unsubscribe.
constexpr uint8_t kPlayerRequestData = 4;      // Pull one round of data (PULL mode).
constexpr uint8_t kPlayerRequestDataMode = 5;  // PUSH = 1, PULL = 2.
constexpr uint8_t kDataModePush = 1;
constexpr uint8_t kDataModePull = 2;
constexpr uint8_t kSynchOk = 1;
constexpr uint8_t kSynchOverflow = 2;
constexpr uint8_t kPosition2dDataState = 1;
constexpr uint8_t kLaserDataScan = 1;
constexpr uint8_t kLaserDataScanPose = 2;
constexpr uint8_t kRequestGetGeometry = 1;  // position2d, laser and ranger alike.
constexpr uint8_t kRangerDataRange = 1;
constexpr uint8_t kRangerRequestGetConfig = 5;
constexpr uint8_t kAccessOpen = 1;
constexpr uint8_t kAccessClose = 2;

struct DeviceAddress {
  uint32_t host = 0;
  uint32_t robot = 0;
  uint16_t interface = 0;
  uint16_t index = 0;
};

struct MessageHeader {
  DeviceAddress address;
  uint8_t type = 0;
  uint8_t subtype = 0;
  double timestamp = 0.0;  // Seconds since the epoch, the sender's clock.
  uint32_t sequence = 0;
  uint32_t size = 0;  // Payload bytes that follow.
};

std::array<uint8_t, kHeaderSize> EncodeHeader(const MessageHeader& header);
core::Status DecodeHeader(const uint8_t* bytes, MessageHeader* header);  // kHeaderSize bytes.

// A server's banner: ok when it starts with "Player v."; `version` gets the rest.
core::Status CheckBanner(const uint8_t* bytes, std::string* version);  // kBannerSize bytes.
std::array<uint8_t, kBannerSize> MakeBanner(const std::string& version);

// position2d DATA_STATE: the odometric pose and velocity.
struct Position2dState {
  double x = 0.0, y = 0.0, yaw = 0.0;
  double vx = 0.0, vy = 0.0, vyaw = 0.0;
  bool stall = false;
};
std::vector<uint8_t> EncodePosition2dState(const Position2dState& state);
core::Status DecodePosition2dState(const std::vector<uint8_t>& payload, Position2dState* state);

// laser DATA_SCAN (and the scan part of DATA_SCANPOSE).
struct LaserScanData {
  float min_angle = 0.0f, max_angle = 0.0f, resolution = 0.0f, max_range = 0.0f;
  std::vector<float> ranges;
  std::vector<uint8_t> intensity;
  uint32_t id = 0;
};
std::vector<uint8_t> EncodeLaserScan(const LaserScanData& scan);
core::Status DecodeLaserScan(const std::vector<uint8_t>& payload, LaserScanData* scan);

// REQ_GET_GEOM reply of position2d and laser: pose (x y z roll pitch yaw) and size (w l h).
struct Geometry {
  std::array<double, 6> pose = {};
  std::array<double, 3> size = {};
};
std::vector<uint8_t> EncodeGeometry(const Geometry& geometry);
core::Status DecodeGeometry(const std::vector<uint8_t>& payload, Geometry* geometry);

// ranger (Player 3, interface 62; libplayerinterface/interfaces/062_ranger.def). DATA_RANGE:
// ranges_count, again, N doubles. REQ_GET_CONFIG reply: min_angle, max_angle, angular_res,
// [min_range,] max_range, range_res, frequency as doubles: Player releases before min_range
// was added send 6, later ones 7; both decode. REQ_GET_GEOM reply: the laser's pose and size,
// then element_poses (count, again, 6 doubles each) and element_sizes (count, again, 3 each).
struct RangerConfig {
  double min_angle = 0.0, max_angle = 0.0, angular_res = 0.0;
  double min_range = 0.0, max_range = 0.0, range_res = 0.0, frequency = 0.0;
};
std::vector<uint8_t> EncodeRangerRanges(const std::vector<double>& ranges);
core::Status DecodeRangerRanges(const std::vector<uint8_t>& payload, std::vector<double>* ranges);
std::vector<uint8_t> EncodeRangerConfig(const RangerConfig& config);  // The 7-double layout.
core::Status DecodeRangerConfig(const std::vector<uint8_t>& payload, RangerConfig* config);
std::vector<uint8_t> EncodeRangerGeometry(const Geometry& geometry);  // No element arrays.
core::Status DecodeRangerGeometry(const std::vector<uint8_t>& payload, Geometry* geometry);

// REQ_DEV: subscribe to (access 1) or leave (2) a device; the reply names the driver.
struct DeviceRequest {
  DeviceAddress address;
  uint8_t access = kAccessOpen;
  std::string driver_name;
};
std::vector<uint8_t> EncodeDeviceRequest(const DeviceRequest& request);
core::Status DecodeDeviceRequest(const std::vector<uint8_t>& payload, DeviceRequest* request);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_PLAYER_MESSAGES_H_
