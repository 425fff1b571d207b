#ifndef RSP_CLIENTS_PLAYER_PLAYER_SIM_SERVER_H_
#define RSP_CLIENTS_PLAYER_PLAYER_SIM_SERVER_H_

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "clients/player/player_log.h"
#include "clients/player/player_messages.h"
#include "core/sim/simulator.h"

// A Player-protocol server for tests and the demo, written from ../shared/player/PROTOCOL.md
// (Player itself is not packaged for Debian): a robot with position2d:0 and laser:0 (also served
// as ranger:0, as Player 3's laser drivers do) whose data come from the RSP simulator or a
// writelog file.
namespace rsp::clients {

// One data message a source produces, at robot time `time` (seconds from the start).
struct SourceMessage {
  double time = 0.0;
  uint16_t interface = 0;
  uint8_t subtype = 0;
  std::vector<uint8_t> payload;
};

class DataSource {
 public:
  virtual ~DataSource() = default;
  virtual bool Next(SourceMessage* message) = 0;  // false at the end.
  virtual Geometry geometry(uint16_t interface) const = 0;
  // The laser's scan geometry, for clients that read it as a Player 3 ranger.
  virtual RangerConfig ranger_config() const = 0;
};

// The simulated robot: position2d DATA_STATE at the odometry rate (the odometric pose), laser
// DATA_SCAN at the laser rate, each scan before the odometry sample that follows it.
std::unique_ptr<DataSource> MakeSimulatorSource(const core::Scenario& scenario,
                                                const core::SimulatorOptions& options,
                                                uint64_t seed);

// A writelog 0.3.0 file (position2d and laser lines; times relative to the first line).
core::Status MakeLogSource(const std::string& path, std::unique_ptr<DataSource>* source);

// A source's position2d or laser message as a writelog entry stamped epoch + its time: what
// MakeLogSource reads back.
core::Status ToLogEntry(const SourceMessage& message, double epoch, LogEntry* entry);

struct PlayerSimOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 0;         // 0 picks a free port.
  double speed = 1.0;        // Multiple of real time; 0: as fast as the connection takes it.
  double epoch = 1.7e9;      // Header timestamps are epoch + robot time.
  bool close_at_end = true;  // Close a client's connection once its data has all been sent.
  // One robot for all clients, like a real Player server: its run goes on in real time (at
  // `speed`) from the first client's subscription, and a client that connects later gets it
  // from there (what was due while no client was connected is lost); false: every client gets
  // its own fresh run.
  bool one_robot = false;
  // Data starts this long after a client's first subscription, so that a client subscribing to
  // several devices gets all of them from the start.
  double start_delay_s = 0.2;
  // A hung robot: at this robot time the data stops but the connection stays open; a PULL
  // data request then gets its RESP_ACK and nothing after it (no SYNCH). Negative: never.
  double silent_after_s = -1.0;
  // Player's per-client queue in PULL mode; new DATA is dropped past it. (PUSH here writes
  // each DATA in turn and the source waits for a slow client: nothing is lost.)
  size_t queue_capacity = 1024;
  std::string version = "3.1.1-rsp-sim";
};

// Serves each client its own fresh run of a source, from the client's first subscription, or
// (one_robot) one run that successive clients continue.
class PlayerSimServer {
 public:
  using SourceFactory = std::function<std::unique_ptr<DataSource>()>;

  static core::Status Start(const PlayerSimOptions& options, SourceFactory factory,
                            std::unique_ptr<PlayerSimServer>* server);
  ~PlayerSimServer();

  uint16_t port() const { return port_; }
  void Stop();

 private:
  class Connection;
  class Robot;
  PlayerSimServer(const PlayerSimOptions& options, SourceFactory factory);
  void Accept();

  PlayerSimOptions options_;
  SourceFactory factory_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_{io_};
  uint16_t port_ = 0;
  std::thread accept_thread_;
  std::atomic<bool> stopping_{false};
  std::mutex mutex_;  // Guards connections_ and robot_.
  std::vector<std::shared_ptr<Connection>> connections_;
  std::shared_ptr<Robot> robot_;  // The one_robot run.
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_PLAYER_SIM_SERVER_H_
