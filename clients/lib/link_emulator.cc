#include "clients/lib/link_emulator.h"

#include <sys/socket.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <random>
#include <sstream>

namespace rsp::clients {

using boost::asio::ip::tcp;
using Clock = std::chrono::steady_clock;

struct LinkEmulator::Pair {
  explicit Pair(boost::asio::io_context& io) : client(io), target(io) {}
  tcp::socket client;
  tcp::socket target;
  std::atomic<bool> cut{false};

  void Shutdown() {
    cut = true;
    ::shutdown(client.native_handle(), SHUT_RDWR);
    ::shutdown(target.native_handle(), SHUT_RDWR);
  }
};

LinkEmulator::LinkEmulator(const LinkOptions& options, std::string host, uint16_t port)
    : options_(options), target_host_(std::move(host)), target_port_(port) {}

core::Status LinkEmulator::Start(const LinkOptions& options, const std::string& target_host,
                                 uint16_t target_port, std::unique_ptr<LinkEmulator>* emulator) {
  std::unique_ptr<LinkEmulator> created(new LinkEmulator(options, target_host, target_port));
  boost::system::error_code error;
  const tcp::endpoint endpoint(boost::asio::ip::make_address("127.0.0.1"), 0);
  created->acceptor_.open(endpoint.protocol(), error);
  if (!error) created->acceptor_.bind(endpoint, error);
  if (!error) created->acceptor_.listen(16, error);
  if (error) return {core::StatusCode::kUnavailable, "link emulator: " + error.message()};
  created->port_ = created->acceptor_.local_endpoint().port();
  created->accept_thread_ = std::thread([raw = created.get()] { raw->Accept(); });
  if (options.cut_every_s > 0.0) {
    created->cut_thread_ = std::thread([raw = created.get()] { raw->Cut(); });
  }
  *emulator = std::move(created);
  return core::Status::Ok();
}

void LinkEmulator::Accept() {
  while (!stopping_) {
    auto pair = std::make_shared<Pair>(io_);
    boost::system::error_code error;
    acceptor_.accept(pair->client, error);
    if (error || stopping_) break;
    if (Clock::now().time_since_epoch().count() < outage_until_ns_) {
      ++refused_;
      pair->client.close(error);
      continue;
    }
    tcp::resolver resolver(io_);
    boost::asio::connect(
        pair->target, resolver.resolve(target_host_, std::to_string(target_port_), error), error);
    if (error) continue;  // The target is down: the client sees its connection closed.
    pair->client.set_option(tcp::no_delay(true), error);
    pair->target.set_option(tcp::no_delay(true), error);
    ++connections_;
    std::lock_guard<std::mutex> lock(mutex_);
    pairs_.push_back(pair);
    threads_.emplace_back([this, pair] { Pump(pair, true); });
    threads_.emplace_back([this, pair] { Pump(pair, false); });
  }
}

void LinkEmulator::Cut() {
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.cut_every_s));
  auto next = Clock::now() + period;
  while (!stopping_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (Clock::now() < next) continue;
    next += period;
    outage_until_ns_ = (Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(options_.cut_duration_s)))
                           .time_since_epoch()
                           .count();
    std::lock_guard<std::mutex> lock(mutex_);
    bool any = false;
    for (auto& pair : pairs_) {
      if (!pair->cut) {
        pair->Shutdown();
        any = true;
      }
    }
    if (any) ++cuts_;
  }
}

void LinkEmulator::Pump(std::shared_ptr<Pair> pair, bool upstream) {
  tcp::socket& from = upstream ? pair->client : pair->target;
  tcp::socket& to = upstream ? pair->target : pair->client;
  std::mt19937_64 rng(options_.seed + (upstream ? 0 : 1));
  std::uniform_real_distribution<double> jitter(0.0, options_.jitter_s);
  Clock::time_point released = Clock::now();
  std::vector<uint8_t> buffer(16 * 1024);
  while (!pair->cut) {
    boost::system::error_code error;
    const size_t size = from.read_some(boost::asio::buffer(buffer), error);
    if (error || size == 0) break;
    // A chunk leaves after the latency, never before the previous one, and no faster than
    // the bandwidth allows.
    auto due =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                           options_.delay_s + (options_.jitter_s > 0 ? jitter(rng) : 0.0)));
    due = std::max(due, released);
    if (options_.bandwidth_bytes_per_s > 0.0) {
      due = std::max(
          due, released + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                              size / options_.bandwidth_bytes_per_s)));
    }
    std::this_thread::sleep_until(due);
    released = due;
    if (pair->cut) break;
    boost::asio::write(to, boost::asio::buffer(buffer.data(), size), error);
    if (error) break;
    (upstream ? bytes_up_ : bytes_down_) += size;
  }
  pair->Shutdown();
}

LinkStats LinkEmulator::stats() const {
  return {connections_, refused_, cuts_, bytes_up_, bytes_down_};
}

core::Status ParseLinkSpec(const std::string& spec, LinkOptions* options) {
  std::stringstream items(spec);
  std::string item;
  double jitter_ms = 0.0, delay_ms = 0.0;
  while (std::getline(items, item, ',')) {
    const size_t eq = item.find('=');
    double value = 0.0;
    try {
      size_t used = 0;
      if (eq == std::string::npos) throw std::invalid_argument(item);
      value = std::stod(item.substr(eq + 1), &used);
      if (used != item.size() - eq - 1 || value < 0.0) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      return core::Status::InvalidArgument("link: '" + item + "' is not key=non-negative number");
    }
    const std::string key = item.substr(0, eq);
    if (key == "delay_ms")
      delay_ms = value;
    else if (key == "jitter_ms")
      jitter_ms = value;
    else if (key == "kbps")
      options->bandwidth_bytes_per_s = value * 1000.0 / 8.0;
    else if (key == "cut_every_s")
      options->cut_every_s = value;
    else if (key == "cut_s")
      options->cut_duration_s = value;
    else if (key == "seed")
      options->seed = static_cast<uint64_t>(value);
    else
      return core::Status::InvalidArgument("link: unknown key '" + key + "'");
  }
  if (jitter_ms > delay_ms) {
    return core::Status::InvalidArgument("link: jitter_ms must not exceed delay_ms");
  }
  // delay +- jitter: the emulator adds a uniform [0, jitter_s] to a fixed delay.
  options->delay_s = (delay_ms - jitter_ms) / 1000.0;
  options->jitter_s = 2.0 * jitter_ms / 1000.0;
  return core::Status::Ok();
}

void LinkEmulator::Stop() {
  if (stopping_.exchange(true)) return;
  ::shutdown(acceptor_.native_handle(), SHUT_RDWR);
  boost::system::error_code ignored;
  acceptor_.close(ignored);
  if (accept_thread_.joinable()) accept_thread_.join();
  if (cut_thread_.joinable()) cut_thread_.join();
  std::vector<std::thread> threads;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& pair : pairs_) pair->Shutdown();
    threads.swap(threads_);
  }
  for (auto& thread : threads) thread.join();
}

LinkEmulator::~LinkEmulator() { Stop(); }

}  // namespace rsp::clients
