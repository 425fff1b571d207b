#ifndef RSP_CLIENTS_LIB_LINK_EMULATOR_H_
#define RSP_CLIENTS_LIB_LINK_EMULATOR_H_

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/common/status.h"

namespace rsp::clients {

// What the emulated wireless link does to the bytes crossing it, each direction alike.
struct LinkOptions {
  double delay_s = 0.0;                // Fixed one-way latency.
  double jitter_s = 0.0;               // Extra latency, uniform in [0, jitter_s] per chunk.
  double bandwidth_bytes_per_s = 0.0;  // 0: unlimited.
  double cut_every_s = 0.0;            // Every so often all connections are cut; 0: never.
  uint64_t seed = 1;
  double cut_duration_s = 0.0;  // After a cut, new connections are refused this long.
};

// "delay_ms=50,jitter_ms=20,kbps=1000,cut_every_s=30,cut_s=2,seed=1" (any subset): a one-way
// delay of 50 +- 20 ms, 1 Mbit/s each way, a 2 s outage every 30 s.
core::Status ParseLinkSpec(const std::string& spec, LinkOptions* options);

struct LinkStats {
  int connections = 0;  // Accepted and forwarded.
  int refused = 0;      // Accepted during an outage and closed at once.
  int cuts = 0;
  uint64_t bytes_up = 0;    // Client to target.
  uint64_t bytes_down = 0;  // Target to client.
};

// A small TCP proxy on loopback that forwards to a target through an emulated poor link. Test
// tooling (the bridge's "over a wireless link" tests) and rsp-eval's --link; order of bytes is
// always kept.
class LinkEmulator {
 public:
  static core::Status Start(const LinkOptions& options, const std::string& target_host,
                            uint16_t target_port, std::unique_ptr<LinkEmulator>* emulator);
  ~LinkEmulator();

  uint16_t port() const { return port_; }
  int cuts() const { return cuts_; }
  LinkStats stats() const;
  void Stop();

 private:
  struct Pair;
  LinkEmulator(const LinkOptions& options, std::string host, uint16_t port);
  void Accept();
  void Cut();
  void Pump(std::shared_ptr<Pair> pair, bool upstream);

  LinkOptions options_;
  std::string target_host_;
  uint16_t target_port_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_{io_};
  uint16_t port_ = 0;
  std::atomic<bool> stopping_{false};
  std::atomic<int> cuts_{0};
  std::atomic<int> connections_{0}, refused_{0};
  std::atomic<uint64_t> bytes_up_{0}, bytes_down_{0};
  std::atomic<int64_t> outage_until_ns_{0};  // steady_clock nanoseconds.
  std::thread accept_thread_, cut_thread_;
  std::mutex mutex_;  // Guards pairs_ and threads_.
  std::vector<std::shared_ptr<Pair>> pairs_;
  std::vector<std::thread> threads_;
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_LIB_LINK_EMULATOR_H_
