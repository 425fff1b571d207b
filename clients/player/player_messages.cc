#include "clients/player/player_messages.h"

#include <algorithm>
#include <cstring>

#include "clients/player/xdr.h"

namespace rsp::clients {
namespace {

constexpr char kBannerPrefix[] = "Player v.";
constexpr size_t kMaxBeams = 65536;  // Far beyond any laser; bounds what a bad peer can claim.

core::Status Malformed(const std::string& what) {
  return core::Status::InvalidArgument("malformed Player " + what);
}

void EncodeAddress(const DeviceAddress& address, XdrWriter* w) {
  w->U32(address.host);
  w->U32(address.robot);
  w->U32(address.interface);
  w->U32(address.index);
}

bool DecodeAddress(XdrReader* r, DeviceAddress* address) {
  uint32_t interface = 0, index = 0;
  if (!r->U32(&address->host) || !r->U32(&address->robot) || !r->U32(&interface) ||
      !r->U32(&index) || interface > 0xffff || index > 0xffff) {
    return false;
  }
  address->interface = static_cast<uint16_t>(interface);
  address->index = static_cast<uint16_t>(index);
  return true;
}

// A `_count` array: the count, the count again as the XDR length, then the elements.
bool ReadCount(XdrReader* r, size_t max, uint32_t* count) {
  uint32_t again = 0;
  return r->U32(count) && r->U32(&again) && *count == again && *count <= max;
}

}  // namespace

std::array<uint8_t, kHeaderSize> EncodeHeader(const MessageHeader& header) {
  XdrWriter w;
  EncodeAddress(header.address, &w);
  w.U32(header.type);
  w.U32(header.subtype);
  w.F64(header.timestamp);
  w.U32(header.sequence);
  w.U32(header.size);
  std::array<uint8_t, kHeaderSize> bytes;
  std::memcpy(bytes.data(), w.bytes().data(), kHeaderSize);
  return bytes;
}

core::Status DecodeHeader(const uint8_t* bytes, MessageHeader* header) {
  XdrReader r(bytes, kHeaderSize);
  uint32_t type = 0, subtype = 0;
  if (!DecodeAddress(&r, &header->address) || !r.U32(&type) || !r.U32(&subtype) ||
      !r.F64(&header->timestamp) || !r.U32(&header->sequence) || !r.U32(&header->size) ||
      type > 0xff || subtype > 0xff) {
    return Malformed("message header");
  }
  header->type = static_cast<uint8_t>(type);
  header->subtype = static_cast<uint8_t>(subtype);
  return core::Status::Ok();
}

core::Status CheckBanner(const uint8_t* bytes, std::string* version) {
  const size_t prefix = sizeof(kBannerPrefix) - 1;
  if (std::memcmp(bytes, kBannerPrefix, prefix) != 0) {
    return core::Status::InvalidArgument("not a Player server: its banner does not start with '" +
                                         std::string(kBannerPrefix) + "'");
  }
  const char* text = reinterpret_cast<const char*>(bytes);
  *version = std::string(text + prefix, strnlen(text + prefix, kBannerSize - prefix));
  return core::Status::Ok();
}

std::array<uint8_t, kBannerSize> MakeBanner(const std::string& version) {
  std::array<uint8_t, kBannerSize> bytes = {};
  const std::string text = kBannerPrefix + version;
  std::memcpy(bytes.data(), text.data(), std::min(text.size(), kBannerSize));
  return bytes;
}

std::vector<uint8_t> EncodePosition2dState(const Position2dState& s) {
  XdrWriter w;
  for (const double value : {s.x, s.y, s.yaw, s.vx, s.vy, s.vyaw}) w.F64(value);
  w.U32(s.stall ? 1 : 0);
  return w.bytes();
}

core::Status DecodePosition2dState(const std::vector<uint8_t>& payload, Position2dState* s) {
  XdrReader r(payload.data(), payload.size());
  uint32_t stall = 0;
  if (!r.F64(&s->x) || !r.F64(&s->y) || !r.F64(&s->yaw) || !r.F64(&s->vx) || !r.F64(&s->vy) ||
      !r.F64(&s->vyaw) || !r.U32(&stall)) {
    return Malformed("position2d state (" + std::to_string(payload.size()) + " bytes, want 52)");
  }
  s->stall = stall != 0;
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeLaserScan(const LaserScanData& scan) {
  XdrWriter w;
  w.F32(scan.min_angle);
  w.F32(scan.max_angle);
  w.F32(scan.resolution);
  w.F32(scan.max_range);
  w.U32(static_cast<uint32_t>(scan.ranges.size()));
  w.U32(static_cast<uint32_t>(scan.ranges.size()));
  for (const float range : scan.ranges) w.F32(range);
  w.U32(static_cast<uint32_t>(scan.intensity.size()));
  w.U32(static_cast<uint32_t>(scan.intensity.size()));
  w.PaddedBytes(scan.intensity.data(), scan.intensity.size());
  w.U32(scan.id);
  return w.bytes();
}

core::Status DecodeLaserScan(const std::vector<uint8_t>& payload, LaserScanData* scan) {
  XdrReader r(payload.data(), payload.size());
  uint32_t count = 0;
  if (!r.F32(&scan->min_angle) || !r.F32(&scan->max_angle) || !r.F32(&scan->resolution) ||
      !r.F32(&scan->max_range) || !ReadCount(&r, kMaxBeams, &count)) {
    return Malformed("laser scan header");
  }
  scan->ranges.resize(count);
  for (float& range : scan->ranges) {
    if (!r.F32(&range)) return Malformed("laser scan: fewer ranges than its count");
  }
  if (!ReadCount(&r, kMaxBeams, &count) || !r.PaddedBytes(count, &scan->intensity) ||
      !r.U32(&scan->id)) {
    return Malformed("laser scan intensities or id");
  }
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeRangerRanges(const std::vector<double>& ranges) {
  XdrWriter w;
  w.U32(static_cast<uint32_t>(ranges.size()));
  w.U32(static_cast<uint32_t>(ranges.size()));
  for (const double range : ranges) w.F64(range);
  return w.bytes();
}

core::Status DecodeRangerRanges(const std::vector<uint8_t>& payload, std::vector<double>* ranges) {
  XdrReader r(payload.data(), payload.size());
  uint32_t count = 0;
  if (!ReadCount(&r, kMaxBeams, &count)) return Malformed("ranger ranges count");
  ranges->resize(count);
  for (double& range : *ranges) {
    if (!r.F64(&range)) return Malformed("ranger data: fewer ranges than its count");
  }
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeRangerConfig(const RangerConfig& c) {
  XdrWriter w;
  for (const double value : {c.min_angle, c.max_angle, c.angular_res, c.min_range, c.max_range,
                             c.range_res, c.frequency}) {
    w.F64(value);
  }
  return w.bytes();
}

core::Status DecodeRangerConfig(const std::vector<uint8_t>& payload, RangerConfig* c) {
  const bool with_min_range = payload.size() == 7 * 8;
  if (!with_min_range && payload.size() != 6 * 8) {
    return Malformed("ranger config (" + std::to_string(payload.size()) + " bytes, want 48 or 56)");
  }
  XdrReader r(payload.data(), payload.size());
  *c = RangerConfig();
  r.F64(&c->min_angle);
  r.F64(&c->max_angle);
  r.F64(&c->angular_res);
  if (with_min_range) r.F64(&c->min_range);
  r.F64(&c->max_range);
  r.F64(&c->range_res);
  r.F64(&c->frequency);
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeRangerGeometry(const Geometry& geometry) {
  std::vector<uint8_t> bytes = EncodeGeometry(geometry);
  XdrWriter counts;
  for (int k = 0; k < 4; ++k) counts.U32(0);  // No element poses, no element sizes.
  bytes.insert(bytes.end(), counts.bytes().begin(), counts.bytes().end());
  return bytes;
}

core::Status DecodeRangerGeometry(const std::vector<uint8_t>& payload, Geometry* geometry) {
  XdrReader r(payload.data(), payload.size());
  for (double& value : geometry->pose) {
    if (!r.F64(&value)) return Malformed("ranger geometry pose");
  }
  for (double& value : geometry->size) {
    if (!r.F64(&value)) return Malformed("ranger geometry size");
  }
  for (const int doubles_each : {6, 3}) {  // element_poses, then element_sizes: skipped.
    uint32_t count = 0;
    if (!ReadCount(&r, kMaxBeams, &count)) return Malformed("ranger geometry element count");
    for (uint32_t k = 0; k < count * doubles_each; ++k) {
      double ignored = 0.0;
      if (!r.F64(&ignored)) return Malformed("ranger geometry: fewer elements than their count");
    }
  }
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeGeometry(const Geometry& geometry) {
  XdrWriter w;
  for (const double value : geometry.pose) w.F64(value);
  for (const double value : geometry.size) w.F64(value);
  return w.bytes();
}

core::Status DecodeGeometry(const std::vector<uint8_t>& payload, Geometry* geometry) {
  XdrReader r(payload.data(), payload.size());
  for (double& value : geometry->pose) {
    if (!r.F64(&value)) return Malformed("geometry (want 72 bytes)");
  }
  for (double& value : geometry->size) {
    if (!r.F64(&value)) return Malformed("geometry (want 72 bytes)");
  }
  return core::Status::Ok();
}

std::vector<uint8_t> EncodeDeviceRequest(const DeviceRequest& request) {
  XdrWriter w;
  EncodeAddress(request.address, &w);
  w.U32(request.access);
  // A driver name travels NUL terminated ("readlog\0", count 8); a request sends none.
  std::string name = request.driver_name;
  if (!name.empty()) name.push_back('\0');
  w.U32(static_cast<uint32_t>(name.size()));
  w.Opaque(reinterpret_cast<const uint8_t*>(name.data()), name.size());
  return w.bytes();
}

core::Status DecodeDeviceRequest(const std::vector<uint8_t>& payload, DeviceRequest* request) {
  XdrReader r(payload.data(), payload.size());
  uint32_t access = 0, name_count = 0;
  std::vector<uint8_t> name;
  if (!DecodeAddress(&r, &request->address) || !r.U32(&access) || !r.U32(&name_count) ||
      !r.Opaque(256, &name) || name.size() != name_count || access > 0xff) {
    return Malformed("device request");
  }
  request->access = static_cast<uint8_t>(access);
  // The driver name travels NUL terminated ("readlog\0").
  request->driver_name.assign(name.begin(), std::find(name.begin(), name.end(), uint8_t{0}));
  return core::Status::Ok();
}

}  // namespace rsp::clients
