#include "clients/player/player_sim_server.h"

#include <sys/socket.h>

#include <algorithm>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <mutex>
#include <optional>

#include "clients/player/player_log.h"
#include "clients/player/xdr.h"

namespace rsp::clients {
namespace {

using boost::asio::ip::tcp;
constexpr uint32_t kLocalHost = 16777343;  // 127.0.0.1 as Player puts it in headers.

class SimulatorSource : public DataSource {
 public:
  SimulatorSource(const core::Scenario& scenario, const core::SimulatorOptions& options,
                  uint64_t seed)
      : scenario_(scenario), simulator_(scenario, options, seed) {}

  bool Next(SourceMessage* message) override {
    if (pending_.empty()) {
      core::SimulationStep step;
      if (!simulator_.Next(&step)) return false;
      if (step.scan) pending_.push_back(Scan(*step.scan));
      pending_.push_back(Odometry(step));
    }
    *message = std::move(pending_.front());
    pending_.pop_front();
    return true;
  }

  Geometry geometry(uint16_t interface) const override {
    Geometry geometry;
    if (interface == kInterfaceLaser) {
      geometry.pose = {
          scenario_.laser.robot_T_sensor.x,    scenario_.laser.robot_T_sensor.y, 0.2, 0.0, 0.0,
          scenario_.laser.robot_T_sensor.theta};
      geometry.size = {0.05, 0.05, 0.07};
    } else {
      geometry.size = {0.38, 0.45, 0.24};  // Pioneer P3-DX footprint.
    }
    return geometry;
  }

  RangerConfig ranger_config() const override {
    const core::LaserOptions& laser = scenario_.laser;
    RangerConfig config;
    config.min_angle = -0.5 * laser.field_of_view_rad;
    config.max_angle = 0.5 * laser.field_of_view_rad;
    config.angular_res = laser.angular_resolution_rad;
    config.min_range = laser.min_range_m;
    config.max_range = scenario_.laser_physical_range_m;
    config.frequency = 10.0;
    return config;
  }

 private:
  SourceMessage Scan(const core::LaserScan& scan) {
    LaserScanData data;
    data.id = ++scan_id_;  // Laser drivers number their scans.
    data.min_angle = static_cast<float>(scan.angle_min);
    data.resolution = static_cast<float>(scan.angle_increment);
    data.max_angle =
        static_cast<float>(scan.angle_min + (scan.ranges.size() - 1) * scan.angle_increment);
    data.max_range = static_cast<float>(scenario_.laser_physical_range_m);
    data.ranges.assign(scan.ranges.begin(), scan.ranges.end());
    for (const double intensity : scan.intensities) {  // Player's laser intensity is a byte.
      data.intensity.push_back(static_cast<uint8_t>(std::clamp(intensity, 0.0, 255.0)));
    }
    return {scan.time, kInterfaceLaser, kLaserDataScan, EncodeLaserScan(data)};
  }

  SourceMessage Odometry(const core::SimulationStep& step) {
    Position2dState state;
    state.x = step.odometry.pose.x;
    state.y = step.odometry.pose.y;
    state.yaw = step.odometry.pose.theta;
    if (step.time > previous_time_) {
      const double dt = step.time - previous_time_;
      state.vx = std::hypot(state.x - previous_.x, state.y - previous_.y) / dt;
      state.vyaw = core::WrapAngle(state.yaw - previous_.theta) / dt;
    }
    previous_ = step.odometry.pose;
    previous_time_ = step.time;
    return {step.time, kInterfacePosition2d, kPosition2dDataState, EncodePosition2dState(state)};
  }

  core::Scenario scenario_;
  core::Simulator simulator_;
  std::deque<SourceMessage> pending_;
  core::Pose2 previous_;
  double previous_time_ = 0.0;
  uint32_t scan_id_ = 0;
};

}  // namespace

// The one_robot run, read by successive connections: each Next is serialised, and the run's
// clock starts with the first client's data and keeps going between clients.
class PlayerSimServer::Robot : public DataSource {
 public:
  explicit Robot(std::unique_ptr<DataSource> source) : source_(std::move(source)) {}
  bool Next(SourceMessage* message) override {
    std::lock_guard<std::mutex> lock(mutex_);
    return source_->Next(message);
  }
  Geometry geometry(uint16_t interface) const override { return source_->geometry(interface); }
  RangerConfig ranger_config() const override { return source_->ranger_config(); }
  std::chrono::steady_clock::time_point Start(std::chrono::steady_clock::time_point candidate) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!start_) start_ = candidate;
    return *start_;
  }

 private:
  std::mutex mutex_;
  std::unique_ptr<DataSource> source_;
  std::optional<std::chrono::steady_clock::time_point> start_;
};

namespace {

class LogSource : public DataSource {
 public:
  std::vector<SourceMessage> messages;
  Geometry laser, base;
  RangerConfig scan_config;  // From the first scan.
  size_t next = 0;

  bool Next(SourceMessage* message) override {
    if (next >= messages.size()) return false;
    *message = messages[next++];
    return true;
  }
  Geometry geometry(uint16_t interface) const override {
    return interface == kInterfaceLaser ? laser : base;
  }
  RangerConfig ranger_config() const override { return scan_config; }
};

}  // namespace

std::unique_ptr<DataSource> MakeSimulatorSource(const core::Scenario& scenario,
                                                const core::SimulatorOptions& options,
                                                uint64_t seed) {
  return std::make_unique<SimulatorSource>(scenario, options, seed);
}

core::Status MakeLogSource(const std::string& path, std::unique_ptr<DataSource>* source) {
  std::ifstream file(path);
  if (!file) return core::Status::NotFound("cannot read Player log " + path);
  PlayerLogReader reader(&file);
  auto log = std::make_unique<LogSource>();
  std::optional<double> start;
  while (auto entry = reader.Next()) {
    if (auto* geometry = std::get_if<Geometry>(&entry->payload)) {
      (entry->address.interface == kInterfaceLaser ? log->laser : log->base) = *geometry;
      continue;
    }
    if (!start) start = entry->time;
    SourceMessage message{entry->time - *start, entry->address.interface, entry->subtype, {}};
    if (auto* state = std::get_if<Position2dState>(&entry->payload)) {
      message.payload = EncodePosition2dState(*state);
    } else if (auto* scan = std::get_if<LaserScanData>(&entry->payload)) {
      message.payload = EncodeLaserScan(*scan);
    } else if (auto* with_pose = std::get_if<LaserScanWithPose>(&entry->payload)) {
      message.subtype = kLaserDataScan;  // Served as a plain scan.
      message.payload = EncodeLaserScan(with_pose->scan);
    }
    if (message.interface == kInterfaceLaser && log->scan_config.angular_res == 0.0) {
      LaserScanData first;
      if (DecodeLaserScan(message.payload, &first).ok()) {
        log->scan_config = {
            first.min_angle, first.max_angle, first.resolution, 0.0, first.max_range, 0.0, 10.0};
      }
    }
    log->messages.push_back(std::move(message));
  }
  RSP_RETURN_IF_ERROR(reader.status());
  *source = std::move(log);
  return core::Status::Ok();
}

core::Status ToLogEntry(const SourceMessage& message, double epoch, LogEntry* entry) {
  *entry = LogEntry();
  entry->time = epoch + message.time;
  entry->address.interface = message.interface;
  entry->type = kData;
  entry->subtype = message.subtype;
  if (message.interface == kInterfacePosition2d) {
    Position2dState state;
    RSP_RETURN_IF_ERROR(DecodePosition2dState(message.payload, &state));
    entry->payload = state;
    return core::Status::Ok();
  }
  if (message.interface == kInterfaceLaser) {
    LaserScanData scan;
    RSP_RETURN_IF_ERROR(DecodeLaserScan(message.payload, &scan));
    entry->payload = scan;
    return core::Status::Ok();
  }
  return core::Status::InvalidArgument("no writelog line for interface " +
                                       std::to_string(message.interface));
}

// One client: a reader thread answering requests, a data thread producing DATA in time.
// mutex_ guards the mode, subscriptions, PULL queue and flags; write_mutex_ the socket's writes.
class PlayerSimServer::Connection {
 public:
  // `robot` is the one_robot run (then also `source`), or null.
  Connection(tcp::socket socket, const PlayerSimOptions& options,
             std::shared_ptr<DataSource> source, std::shared_ptr<Robot> robot, uint16_t port)
      : socket_(std::move(socket)),
        options_(options),
        source_(std::move(source)),
        robot_(std::move(robot)),
        port_(port) {
    const auto banner = MakeBanner(options_.version);
    boost::system::error_code error;
    boost::asio::write(socket_, boost::asio::buffer(banner), error);
    reader_ = std::thread([this] { ReadLoop(); });
    data_ = std::thread([this] { DataLoop(); });
  }

  ~Connection() { Stop(); }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    changed_.notify_all();
    ::shutdown(socket_.native_handle(), SHUT_RDWR);  // Unblocks the reader.
    if (reader_.joinable()) reader_.join();
    if (data_.joinable()) data_.join();
    boost::system::error_code ignored;
    socket_.close(ignored);
  }

 private:
  bool Write(uint8_t type, uint16_t interface, uint8_t subtype, const std::vector<uint8_t>& payload,
             double timestamp) {
    MessageHeader header;
    header.address = {kLocalHost, port_, interface, 0};
    header.type = type;
    header.subtype = subtype;
    header.timestamp = timestamp;
    header.size = static_cast<uint32_t>(payload.size());
    std::lock_guard<std::mutex> lock(write_mutex_);
    header.sequence = sequence_++;
    const auto head = EncodeHeader(header);
    boost::system::error_code error;
    const std::array<boost::asio::const_buffer, 2> buffers = {boost::asio::buffer(head),
                                                              boost::asio::buffer(payload)};
    boost::asio::write(socket_, buffers, error);
    return !error;
  }

  double Now() const {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }

  void ReadLoop() {
    for (;;) {
      std::array<uint8_t, kHeaderSize> head;
      boost::system::error_code error;
      boost::asio::read(socket_, boost::asio::buffer(head), error);
      MessageHeader header;
      if (error || !DecodeHeader(head.data(), &header).ok() || header.size > (1u << 20)) break;
      std::vector<uint8_t> payload(header.size);
      boost::asio::read(socket_, boost::asio::buffer(payload), error);
      if (error) break;
      if (header.type == kRequest) Answer(header, payload);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
    changed_.notify_all();
  }

  void Answer(const MessageHeader& request, const std::vector<uint8_t>& payload) {
    const uint16_t interface = request.address.interface;
    const uint8_t subtype = request.subtype;
    if (interface == kInterfacePlayer && subtype == kPlayerRequestDataMode && payload.size() == 4) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        mode_ = payload[3];
      }
      Write(kResponseAck, interface, subtype, {}, Now());
    } else if (interface == kInterfacePlayer && subtype == kPlayerRequestDevice) {
      DeviceRequest device;
      const bool known = DecodeDeviceRequest(payload, &device).ok() && device.address.index == 0 &&
                         (device.address.interface == kInterfacePosition2d ||
                          device.address.interface == kInterfaceLaser ||
                          device.address.interface == kInterfaceRanger);
      if (!known) {
        device.access = 3;  // Player's answer for a device it does not have.
        device.driver_name.clear();
        Write(kResponseNack, interface, subtype, EncodeDeviceRequest(device), Now());
        return;
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        Subscribed(device.address.interface) = device.access == kAccessOpen;
      }
      changed_.notify_all();
      device.address.host = kLocalHost;
      device.address.robot = port_;
      device.driver_name = "rspsim";
      Write(kResponseAck, interface, subtype, EncodeDeviceRequest(device), Now());
    } else if (interface == kInterfacePlayer && subtype == kPlayerRequestData) {
      std::deque<SourceMessage> round;
      uint32_t dropped = 0;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (silent_) {  // Hung: the request is acknowledged, and that is all.
          Write(kResponseAck, interface, subtype, {}, Now());
          return;
        }
        round.swap(queue_);
        std::swap(dropped, dropped_);
        delivering_ = true;  // The data thread must not hang up mid-round.
      }
      Write(kResponseAck, interface, subtype, {}, Now());
      for (const auto& message : round) {
        Write(kData, message.interface, message.subtype, message.payload,
              options_.epoch + message.time);
      }
      XdrWriter overflow;
      overflow.U32(dropped ? 1 : 0);  // Player 3.1's drop_count is a bool, not a count.
      Write(kSynch, kInterfacePlayer, dropped ? kSynchOverflow : kSynchOk,
            dropped ? overflow.bytes() : std::vector<uint8_t>{}, Now());
      {
        std::lock_guard<std::mutex> lock(mutex_);
        delivering_ = false;
      }
      changed_.notify_all();
    } else if ((interface == kInterfacePosition2d || interface == kInterfaceLaser) &&
               subtype == kRequestGetGeometry) {
      Write(kResponseAck, interface, subtype, EncodeGeometry(source_->geometry(interface)), Now());
    } else if (interface == kInterfaceRanger && subtype == kRequestGetGeometry) {
      Write(kResponseAck, interface, subtype,
            EncodeRangerGeometry(source_->geometry(kInterfaceLaser)), Now());
    } else if (interface == kInterfaceRanger && subtype == kRangerRequestGetConfig) {
      Write(kResponseAck, interface, subtype, EncodeRangerConfig(source_->ranger_config()), Now());
    } else {
      Write(kResponseNack, interface, subtype, {}, Now());
    }
  }

  bool& Subscribed(uint16_t interface) {
    if (interface == kInterfaceRanger) return ranger_subscribed_;
    return interface == kInterfaceLaser ? laser_subscribed_ : position_subscribed_;
  }

  // A laser scan as ranger DATA_RANGE (the same beams, as doubles).
  static SourceMessage AsRanger(const SourceMessage& laser) {
    LaserScanData scan;
    std::vector<double> ranges;
    if (DecodeLaserScan(laser.payload, &scan).ok())
      ranges.assign(scan.ranges.begin(), scan.ranges.end());
    return {laser.time, kInterfaceRanger, kRangerDataRange, EncodeRangerRanges(ranges)};
  }

  void DataLoop() {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] {
      return closed_ || laser_subscribed_ || position_subscribed_ || ranger_subscribed_;
    });
    const auto joined = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(options_.start_delay_s));
    changed_.wait_until(lock, joined, [&] { return closed_; });
    // one_robot: the run's clock, which went on while no client was connected.
    const auto start = robot_ ? robot_->Start(joined) : joined;
    SourceMessage message;
    while (!closed_) {
      lock.unlock();
      const bool more = source_->Next(&message);
      lock.lock();
      if (!more) break;
      if (options_.silent_after_s >= 0.0 && message.time >= options_.silent_after_s) {
        silent_ = true;  // Connected, subscribed, and never another word.
        return;
      }
      if (options_.speed > 0.0) {
        const auto due = start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                     std::chrono::duration<double>(message.time / options_.speed));
        if (robot_ && due < joined) continue;  // Sent while no client was connected: lost.
        changed_.wait_until(lock, due, [&] { return closed_; });
        if (closed_) break;
      }
      std::vector<SourceMessage> outgoing;
      if (message.interface == kInterfaceLaser && ranger_subscribed_)
        outgoing.push_back(AsRanger(message));
      if (Subscribed(message.interface)) outgoing.push_back(std::move(message));
      bool written = true;
      for (auto& out : outgoing) {
        if (mode_ == kDataModePull) {
          if (queue_.size() < options_.queue_capacity) {
            queue_.push_back(std::move(out));
          } else {
            ++dropped_;  // The next SYNCH says OVERFLOW.
          }
          continue;
        }
        lock.unlock();
        written = Write(kData, out.interface, out.subtype, out.payload, options_.epoch + out.time);
        lock.lock();
        if (!written) break;
      }
      if (!written) break;
    }
    if (!options_.close_at_end || closed_) return;
    // End of data: let a PULL client take what is queued, then hang up.
    changed_.wait(lock, [&] { return closed_ || (queue_.empty() && !delivering_); });
    lock.unlock();
    ::shutdown(socket_.native_handle(), SHUT_RDWR);
  }

  tcp::socket socket_;
  const PlayerSimOptions options_;
  std::shared_ptr<DataSource> source_;
  std::shared_ptr<Robot> robot_;
  const uint16_t port_;
  std::mutex write_mutex_;
  uint32_t sequence_ = 0;
  std::mutex mutex_;
  std::condition_variable changed_;
  uint8_t mode_ = kDataModePush;
  bool laser_subscribed_ = false;
  bool position_subscribed_ = false;
  bool ranger_subscribed_ = false;
  std::deque<SourceMessage> queue_;
  uint32_t dropped_ = 0;
  bool delivering_ = false;  // A PULL round is being written.
  bool silent_ = false;      // Past silent_after_s.
  bool closed_ = false;
  std::thread reader_;
  std::thread data_;
};

PlayerSimServer::PlayerSimServer(const PlayerSimOptions& options, SourceFactory factory)
    : options_(options), factory_(std::move(factory)) {}

core::Status PlayerSimServer::Start(const PlayerSimOptions& options, SourceFactory factory,
                                    std::unique_ptr<PlayerSimServer>* server) {
  std::unique_ptr<PlayerSimServer> created(new PlayerSimServer(options, std::move(factory)));
  boost::system::error_code error;
  const auto address = boost::asio::ip::make_address(options.host, error);
  if (error) return core::Status::InvalidArgument("bad listen host " + options.host);
  const tcp::endpoint endpoint(address, options.port);
  created->acceptor_.open(endpoint.protocol(), error);
  if (!error) created->acceptor_.set_option(tcp::acceptor::reuse_address(true), error);
  if (!error) created->acceptor_.bind(endpoint, error);
  if (!error) created->acceptor_.listen(16, error);
  if (error) {
    return {core::StatusCode::kUnavailable, "cannot listen on " + options.host + ":" +
                                                std::to_string(options.port) + ": " +
                                                error.message()};
  }
  created->port_ = created->acceptor_.local_endpoint().port();
  created->accept_thread_ = std::thread([raw = created.get()] { raw->Accept(); });
  *server = std::move(created);
  return core::Status::Ok();
}

void PlayerSimServer::Accept() {
  while (!stopping_) {
    boost::system::error_code error;
    tcp::socket socket(io_);
    acceptor_.accept(socket, error);
    if (error || stopping_) break;
    socket.set_option(tcp::no_delay(true), error);
    std::lock_guard<std::mutex> lock(mutex_);
    if (options_.one_robot && !robot_) robot_ = std::make_shared<Robot>(factory_());
    std::shared_ptr<DataSource> source = robot_ ? robot_ : std::shared_ptr<DataSource>(factory_());
    connections_.push_back(std::make_shared<Connection>(std::move(socket), options_,
                                                        std::move(source), robot_, port_));
  }
}

void PlayerSimServer::Stop() {
  if (stopping_.exchange(true)) return;
  ::shutdown(acceptor_.native_handle(), SHUT_RDWR);  // Unblocks accept().
  boost::system::error_code ignored;
  acceptor_.close(ignored);
  if (accept_thread_.joinable()) accept_thread_.join();
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& connection : connections_) connection->Stop();
  connections_.clear();
}

PlayerSimServer::~PlayerSimServer() { Stop(); }

}  // namespace rsp::clients
