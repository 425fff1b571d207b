#ifndef RSP_CLIENTS_PLAYER_PLAYER_LOG_H_
#define RSP_CLIENTS_PLAYER_PLAYER_LOG_H_

#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <variant>

#include "clients/player/player_messages.h"

// Player writelog/readlog files, file version 0.3.0 (Player 2.x and 3.x), as described in
// ../shared/player/PROTOCOL.md: one message per line, "time host robot interface index type
// subtype" then the payload's fields. position2d state and geometry, laser scans (with or
// without pose) and laser geometry are understood; other lines are skipped and counted.
namespace rsp::clients {

// A laser scan logged with the robot pose it was taken at (laser 001 002).
struct LaserScanWithPose {
  LaserScanData scan;
  double x = 0.0, y = 0.0, yaw = 0.0;
};

struct LogEntry {
  double time = 0.0;
  DeviceAddress address;
  uint8_t type = 0;
  uint8_t subtype = 0;
  std::variant<Position2dState, LaserScanData, LaserScanWithPose, Geometry> payload;
};

class PlayerLogReader {
 public:
  explicit PlayerLogReader(std::istream* in) : in_(in) {}

  // The next understood entry; nothing at the end of the file or on error (see status()).
  // A malformed line is INVALID_ARGUMENT naming its line number; a file version other than
  // 0.3.0 is refused as soon as its header line is read.
  std::optional<LogEntry> Next();

  const core::Status& status() const { return status_; }
  const std::string& player_version() const { return player_version_; }
  int lines_skipped() const { return skipped_; }

 private:
  std::istream* in_;
  core::Status status_;
  std::string player_version_;
  int line_number_ = 0;
  int skipped_ = 0;
};

// Writes entries in the same format (the header lines first).
class PlayerLogWriter {
 public:
  PlayerLogWriter(std::ostream* out, const std::string& player_version);
  void Write(const LogEntry& entry);

 private:
  std::ostream* out_;
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_PLAYER_LOG_H_
