#include "clients/player/player_log.h"

#include <cstdio>
#include <sstream>
#include <vector>

namespace rsp::clients {
namespace {

const char* InterfaceName(uint16_t interface) {
  switch (interface) {
    case kInterfacePosition2d:
      return "position2d";
    case kInterfaceLaser:
      return "laser";
    default:
      return nullptr;
  }
}

std::optional<uint16_t> InterfaceCode(const std::string& name) {
  if (name == "position2d") return kInterfacePosition2d;
  if (name == "laser") return kInterfaceLaser;
  return std::nullopt;
}

// Reads the (range, intensity) pairs of a laser line.
bool ReadBeams(std::istringstream* fields, LaserScanData* scan) {
  int count = 0;
  if (!(*fields >> count) || count < 0 || count > 65536) return false;
  scan->ranges.resize(count);
  scan->intensity.resize(count);
  for (int k = 0; k < count; ++k) {
    int intensity = 0;
    if (!(*fields >> scan->ranges[k] >> intensity)) return false;
    scan->intensity[k] = static_cast<uint8_t>(intensity);
  }
  return true;
}

}  // namespace

std::optional<LogEntry> PlayerLogReader::Next() {
  std::string line;
  while (status_.ok() && std::getline(*in_, line)) {
    ++line_number_;
    const auto bad = [&](const std::string& why) {
      status_ =
          core::Status::InvalidArgument("log line " + std::to_string(line_number_) + ": " + why);
      return std::nullopt;
    };
    if (line.empty()) continue;
    if (line[0] == '#') {
      // Player's own writelog ends its header lines with a space: values are trimmed.
      const std::string player = "## Player version ", file = "## File version ";
      const auto value = [&](const std::string& key) {
        const std::string rest = line.substr(key.size());
        return rest.substr(0, rest.find_last_not_of(" \t\r") + 1);
      };
      if (line.rfind(player, 0) == 0) player_version_ = value(player);
      if (line.rfind(file, 0) == 0 && value(file) != "0.3.0") {
        return bad("file version '" + value(file) +
                   "' is not supported (Player 2.x/3.x logs are 0.3.0)");
      }
      continue;
    }
    std::istringstream fields(line);
    LogEntry entry;
    std::string interface;
    unsigned index = 0, type = 0, subtype = 0;
    if (!(fields >> entry.time >> entry.address.host >> entry.address.robot >> interface >> index >>
          type >> subtype)) {
      return bad("expected 'time host robot interface index type subtype'");
    }
    const auto code = InterfaceCode(interface);
    if (!code || (type != kData && type != kResponseAck) || index > 0xffff) {
      ++skipped_;
      continue;
    }
    entry.address.interface = *code;
    entry.address.index = static_cast<uint16_t>(index);
    entry.type = static_cast<uint8_t>(type);
    entry.subtype = static_cast<uint8_t>(subtype);
    if (type == kResponseAck && subtype == kRequestGetGeometry) {
      // Geometry: px py yaw then the size (laser: sl sw; position2d the same fields).
      Geometry geometry;
      if (!(fields >> geometry.pose[0] >> geometry.pose[1] >> geometry.pose[5] >>
            geometry.size[1] >> geometry.size[0])) {
        return bad("geometry needs px py yaw length width");
      }
      entry.payload = geometry;
      return entry;
    }
    if (*code == kInterfacePosition2d && subtype == kPosition2dDataState) {
      Position2dState state;
      int stall = 0;
      if (!(fields >> state.x >> state.y >> state.yaw >> state.vx >> state.vy >> state.vyaw >>
            stall)) {
        return bad("position2d state needs x y yaw vx vy vyaw stall");
      }
      state.stall = stall != 0;
      entry.payload = state;
      return entry;
    }
    if (*code == kInterfaceLaser && subtype == kLaserDataScan) {
      LaserScanData scan;
      if (!(fields >> scan.id >> scan.min_angle >> scan.max_angle >> scan.resolution >>
            scan.max_range) ||
          !ReadBeams(&fields, &scan)) {
        return bad("laser scan needs id min max resolution max_range count, then count pairs");
      }
      entry.payload = scan;
      return entry;
    }
    if (*code == kInterfaceLaser && subtype == kLaserDataScanPose) {
      LaserScanWithPose scan;
      if (!(fields >> scan.scan.id >> scan.x >> scan.y >> scan.yaw >> scan.scan.min_angle >>
            scan.scan.max_angle >> scan.scan.resolution >> scan.scan.max_range) ||
          !ReadBeams(&fields, &scan.scan)) {
        return bad(
            "laser scan with pose needs id px py pa min max resolution max_range count, pairs");
      }
      entry.payload = scan;
      return entry;
    }
    ++skipped_;
  }
  return std::nullopt;
}

PlayerLogWriter::PlayerLogWriter(std::ostream* out, const std::string& player_version) : out_(out) {
  *out_ << "## Player version " << player_version << "\n## File version 0.3.0\n";
}

void PlayerLogWriter::Write(const LogEntry& entry) {
  const char* name = InterfaceName(entry.address.interface);
  if (!name) return;
  char head[128];
  std::snprintf(head, sizeof(head), "%014.3f %u %u %s %02u %03u %03u ", entry.time,
                entry.address.host, entry.address.robot, name, entry.address.index, entry.type,
                entry.subtype);
  std::ostringstream line;
  line.precision(9);
  line << head;
  auto beams = [&](const LaserScanData& scan) {
    line << scan.ranges.size();
    for (size_t k = 0; k < scan.ranges.size(); ++k) {
      line << ' ' << scan.ranges[k] << ' '
           << static_cast<int>(k < scan.intensity.size() ? scan.intensity[k] : 0);
    }
  };
  std::visit(
      [&](const auto& payload) {
        using T = std::decay_t<decltype(payload)>;
        if constexpr (std::is_same_v<T, Position2dState>) {
          line << payload.x << ' ' << payload.y << ' ' << payload.yaw << ' ' << payload.vx << ' '
               << payload.vy << ' ' << payload.vyaw << ' ' << (payload.stall ? 1 : 0);
        } else if constexpr (std::is_same_v<T, LaserScanData>) {
          line << payload.id << ' ' << payload.min_angle << ' ' << payload.max_angle << ' '
               << payload.resolution << ' ' << payload.max_range << ' ';
          beams(payload);
        } else if constexpr (std::is_same_v<T, LaserScanWithPose>) {
          line << payload.scan.id << ' ' << payload.x << ' ' << payload.y << ' ' << payload.yaw
               << ' ' << payload.scan.min_angle << ' ' << payload.scan.max_angle << ' '
               << payload.scan.resolution << ' ' << payload.scan.max_range << ' ';
          beams(payload.scan);
        } else {
          line << payload.pose[0] << ' ' << payload.pose[1] << ' ' << payload.pose[5] << ' '
               << payload.size[1] << ' ' << payload.size[0];
        }
      },
      entry.payload);
  *out_ << line.str() << '\n';
}

}  // namespace rsp::clients
