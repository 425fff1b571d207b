#ifndef RSP_CLIENTS_PLAYER_PLAYER_CLIENT_H_
#define RSP_CLIENTS_PLAYER_PLAYER_CLIENT_H_

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <chrono>
#include <deque>
#include <string>
#include <vector>

#include "clients/player/player_messages.h"

namespace rsp::clients {

struct PlayerMessage {
  MessageHeader header;
  std::vector<uint8_t> payload;
};

// A blocking client of a Player 2.x/3.x server, speaking the protocol the way Player's own
// libplayerc does: banner, then requests answered by RESP_ACK/RESP_NACK; in PULL mode each
// Pull() asks for one round of data and reads it up to the SYNCH, in PUSH mode data arrives on
// its own. Every connect, read and write has a deadline (the timeout given to Connect): a
// server that stays connected but goes silent is reported UNAVAILABLE, and the connection is
// closed (a read cut short leaves the stream out of step). One thread owns it.
class PlayerClient {
 public:
  PlayerClient() = default;

  // Connects and reads the banner; `timeout` bounds every later read as well.
  core::Status Connect(const std::string& host, uint16_t port, std::chrono::milliseconds timeout);
  void Close();

  core::Status SetDataMode(uint8_t mode);  // kDataModePush or kDataModePull.
  // Subscribes (access open) to interface:index; `driver` gets the server's driver name.
  core::Status Subscribe(uint16_t interface, uint16_t index, std::string* driver);
  core::Status GetGeometry(uint16_t interface, uint16_t index, Geometry* geometry);
  // The ranger's scan geometry (start angle, resolution, ranges), needed to read its data.
  core::Status GetRangerConfig(uint16_t index, RangerConfig* config);

  // PULL mode: one round of data (RESP_ACK, the queued DATA messages, SYNCH).
  core::Status Pull(std::vector<PlayerMessage>* data);
  // PUSH mode: the next DATA message.
  core::Status NextData(PlayerMessage* data);

  const std::string& server_version() const { return version_; }
  // PULL rounds whose SYNCH said OVERFLOW: the server dropped DATA for this client. Player 3.1
  // says only that (its drop count is a bool): how much is DataGaps' to count.
  uint64_t overflows() const { return overflows_; }
  // Whether the last failure was silence past the timeout (else the link broke or closed).
  bool timed_out() const { return timed_out_; }

 private:
  core::Status Send(uint8_t type, uint16_t interface, uint16_t index, uint8_t subtype,
                    const std::vector<uint8_t>& payload);
  core::Status Read(PlayerMessage* message);
  // Runs one asynchronous operation on io_ until it completes or timeout_ passes (then it is
  // cancelled and the socket closed); `what` names it in the error.
  template <typename Start>
  core::Status RunWithDeadline(const std::string& what, Start start);
  // Sends a request and reads up to its reply; DATA read meanwhile is kept for later.
  core::Status Request(uint16_t interface, uint16_t index, uint8_t subtype,
                       const std::vector<uint8_t>& payload, PlayerMessage* reply);

  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_{io_};
  std::chrono::milliseconds timeout_{5000};
  std::string version_;
  uint32_t sequence_ = 0;
  uint64_t overflows_ = 0;
  bool timed_out_ = false;
  std::deque<PlayerMessage> early_data_;  // DATA that arrived while waiting for a reply.
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_PLAYER_PLAYER_CLIENT_H_
