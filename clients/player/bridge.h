#ifndef RSP_CLIENTS_PLAYER_BRIDGE_H_
#define RSP_CLIENTS_PLAYER_BRIDGE_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "clients/player/player_messages.h"
#include "core/common/pose2.h"
#include "core/common/status.h"
#include "proto/rsp/v1/rsp.pb.h"

namespace rsp::clients {

struct BridgeOptions {
  std::string player_host = "127.0.0.1";
  uint16_t player_port = 6665;
  uint16_t position2d_index = 0;
  uint16_t laser_index = 0;
  bool ranger = false;           // Read the laser as ranger:laser_index (Player 3 drivers).
  bool pull = true;              // PULL like Player's own client; false: PUSH.
  int player_timeout_ms = 5000;  // A silent Player link longer than this is lost.
  // A lost Player link is retried (reconnect, data mode, subscriptions, geometry; backoff
  // 0.1 s doubling to 1 s) for this long before the run ends; 0: the first loss ends it.
  double player_reconnect_s = 0.0;
  // Data the Player server lost for us (a PULL round's OVERFLOW, or gaps in the data's
  // timestamps and scan ids in either mode: see DataGaps) makes the run fail with DATA_LOSS
  // after streaming the rest; true: counted and reported only.
  bool allow_loss = false;
  std::string server;      // rsp-server HOST:PORT.
  std::string session_id;  // Session to create (with `config`) or to attach to.
  bool create_session = true;
  rsp::v1::SessionConfig config;  // Its laser mount is taken from Player's laser geometry if unset.
  double initial_x = 0.0, initial_y = 0.0, initial_theta = 0.0;  // Where the robot starts.
  std::string stream_id = "player-bridge";  // Robot N > 0 of a team: with "-robot-N".
  // Bandwidth mode for slow links: extract cylinders here, with the session's laser and extractor
  // config, and send range-bearing observations instead of raw scans.
  bool extract_on_robot = false;
  // A Player writelog 0.3.0 file instead of a Player server: replayed at `log_speed` times the
  // recorded rate; 0: as fast as the server acknowledges.
  std::string log_path;
  double log_speed = 1.0;
  // Unacknowledged messages the bridge may hold for the server; beyond it Send() waits.
  size_t max_unacked = 20000;
  // Inputs go to the server in batches spanning at most this (the odometry since the last scan
  // and the scan: one message, not eleven); 0: each alone. At most clients::kMaxBatchMs.
  int batch_ms = 100;
  // Reconnects to rsp-server over the run (backoff 20 ms doubling to 2 s); then it fails.
  int max_reconnects = 50;
  // A team session: this robot's id in it, and with `team` set the team the session is
  // created with (the config's robots; initial_x/y/theta are then unused). The first bridge of a
  // team creates the session, the others find it there and stream into it.
  uint32_t robot_id = 0;
  std::optional<rsp::v1::TeamConfig> team;
  // Join the running team session as robot_id (the team's next id) from initial_x/y/theta in
  // the team's frame, or, with join_unknown_start, from a start the team is not told (it maps
  // alone from there until merged): the stream's first message is the join. A robot already in
  // the team (a bridge restarted) streams on without joining again.
  bool join = false;
  bool join_unknown_start = false;
  // Robot time is the Player timestamp less this; unset: its first whole second. A team's
  // bridges give the same base (0: Player's clock as it is), so their times compare.
  std::optional<double> time_base;
};

// The session's estimate of this bridge's robot as the bridge gets it back (a Watch on its own
// session).
struct BridgeEstimate {
  double robot_time = 0.0;
  uint64_t applied_messages = 0;
  core::Pose2 pose;
  Eigen::Vector3d sigma = Eigen::Vector3d::Zero();  // Of x, y (m) and theta (rad).
  bool own_frame = false;  // A team's robot not merged yet: in a frame of its own.
  int confirmed_landmarks = 0;
  int tentative_landmarks = 0;
};

// How the Player side ended (rsp-player-bridge's exit code tells them apart).
enum class BridgeEnd {
  kPlayerClosed,  // The Player server closed the connection (and no reconnect brought data).
  kPlayerSilent,  // It sent nothing for --player-timeout-ms: a hang, or a readlog replay's end.
  kLogEnded,      // The log file ended.
};

struct BridgeReport {
  std::string session_id;
  BridgeEnd end = BridgeEnd::kPlayerClosed;
  std::string end_reason;       // What the Player side last said.
  std::string first_rejection;  // The server's reason for the first message it rejected.
  std::string player_version;
  uint64_t odometry = 0;
  uint64_t scans = 0;
  // Data Player lost for us: PULL rounds whose SYNCH said OVERFLOW (Player 3.1 says only
  // that), and messages missing by the gaps in each stream (either mode; see DataGaps).
  uint64_t player_overflows = 0;
  uint64_t odometry_missing = 0;
  uint64_t scans_missing = 0;
  double largest_gap_s = 0.0;  // The longest stretch of a stream with messages missing.
  bool player_lost_data() const {
    return player_overflows > 0 || odometry_missing > 0 || scans_missing > 0;
  }
  uint64_t bytes_sent = 0;     // To rsp-server, sensor messages as encoded.
  double robot_seconds = 0.0;  // Robot time covered.
  double wall_seconds = 0.0;
  int reconnects = 0;         // Of the rsp-server stream.
  int player_reconnects = 0;  // Lost Player links re-established (resubscribed) with data again.
  uint64_t rejected = 0;
  uint64_t scans_rejected = 0;          // Of `rejected`: scans (raw, or their observations).
  uint64_t observations = 0;            // Bandwidth mode: cylinders sent.
  uint64_t scans_rejected_locally = 0;  // Bandwidth mode: scans the extractor refused.
  uint64_t scans_thinned = 0;           // Not sent: the link was backing up (see RunBridge).
  int log_lines_skipped = 0;            // Log input: lines of interfaces the bridge does not use.
  Geometry robot_geometry;              // position2d's (the robot's footprint in `size`).
  BridgeEstimate estimate;              // With on_estimate: the session's final estimate.
};

// What Player lost for the bridge, in words ("" when nothing): the messages missing by the
// gaps, and the OVERFLOW rounds.
std::string DescribePlayerLoss(const BridgeReport& report);

// Connects to a Player server, subscribes to position2d and laser, reads their geometry, and
// streams odometric poses and raw scans (Player header timestamps, relative to the first whole
// second) into an rsp-server session until the Player side ends; or replays a Player log file
// the same way. `on_progress` (optional) is called after each Player round (or log entry) with
// the report so far.
//
// Overflow policy, for a link slower than the data: odometry is always sent (it is small and
// dead reckoning needs every sample); scans are thinned while more than half of max_unacked
// messages await acknowledgement: every 2nd scan is sent, every 4th above three quarters, none
// at the limit; each one left out is counted in scans_thinned. Nothing is dropped once handed
// to the streamer: it resends across reconnects until acknowledged. Reading Player and sending
// to rsp-server are decoupled (StreamPump): an outage of the server or a cut link does not stop
// the reading of Player, whose queue would overflow; the backlog (queued and unacknowledged)
// drives the thinning, and only odometry can fill the queue to where the reading waits.
// `on_estimate` (optional) watches the session and is called with each pose and landmark
// update it sends back (pose-only updates at most 2 per second), from the watcher's thread,
// and last with the final estimate (read once the stream is all applied).
core::Status RunBridge(const BridgeOptions& options, BridgeReport* report,
                       const std::function<void(const BridgeReport&)>& on_progress = {},
                       const std::function<void(const BridgeEstimate&)>& on_estimate = {});

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_BRIDGE_H_
