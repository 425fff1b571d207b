// Player frames as the bridge reads them off the wire: a 40-byte XDR header, then the payload
// decoded as every message type the bridge and the simulator understand.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "clients/player/player_messages.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp::clients;
  if (size >= kBannerSize) {
    std::string version;
    CheckBanner(data, &version);
  }
  if (size < kHeaderSize) return 0;
  MessageHeader header;
  DecodeHeader(data, &header);
  const std::vector<uint8_t> payload(data + kHeaderSize, data + size);
  Position2dState state;
  DecodePosition2dState(payload, &state);
  LaserScanData scan;
  DecodeLaserScan(payload, &scan);
  Geometry geometry;
  DecodeGeometry(payload, &geometry);
  DecodeRangerGeometry(payload, &geometry);
  std::vector<double> ranges;
  DecodeRangerRanges(payload, &ranges);
  RangerConfig config;
  DecodeRangerConfig(payload, &config);
  DeviceRequest request;
  DecodeDeviceRequest(payload, &request);
  return 0;
}
