#ifndef RSP_TESTS_SUPPORT_LINK_EMULATOR_H_
#define RSP_TESTS_SUPPORT_LINK_EMULATOR_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>

#include "core/common/status.h"

namespace rsp::testing {

// What the emulated wireless link does to the bytes crossing it, each direction alike.
struct LinkOptions {
  double delay_s = 0.0;                // Fixed one-way latency.
  double jitter_s = 0.0;               // Extra latency, uniform in [0, jitter_s] per chunk.
  double bandwidth_bytes_per_s = 0.0;  // 0: unlimited.
  double cut_every_s = 0.0;            // Every so often all connections are cut; 0: never.
  uint64_t seed = 1;
};

// A small TCP proxy on loopback that forwards to a target through an emulated poor link. Test
// tooling (the bridge's "over a wireless link" tests); order of bytes is always kept.
class LinkEmulator {
 public:
  static core::Status Start(const LinkOptions& options, const std::string& target_host,
                            uint16_t target_port, std::unique_ptr<LinkEmulator>* emulator);
  ~LinkEmulator();

  uint16_t port() const { return port_; }
  int cuts() const { return cuts_; }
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
  std::thread accept_thread_, cut_thread_;
  std::mutex mutex_;  // Guards pairs_ and threads_.
  std::vector<std::shared_ptr<Pair>> pairs_;
  std::vector<std::thread> threads_;
};

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_LINK_EMULATOR_H_
