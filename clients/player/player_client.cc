#include "clients/player/player_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <cstring>
#include <optional>

#include "clients/player/xdr.h"

namespace rsp::clients {
namespace {

constexpr uint32_t kMaxPayload = 16u << 20;  // A bad peer cannot make us allocate more.

core::Status Unavailable(const std::string& what) { return {core::StatusCode::kUnavailable, what}; }

// "ranger:0": how Player's own tools name a device.
std::string DeviceName(uint16_t interface, uint16_t index) {
  std::string name;
  switch (interface) {
    case kInterfacePosition2d:
      name = "position2d";
      break;
    case kInterfaceLaser:
      name = "laser";
      break;
    case kInterfaceRanger:
      name = "ranger";
      break;
    default:
      name = "interface " + std::to_string(interface);
  }
  return name + ":" + std::to_string(index);
}

}  // namespace

template <typename Start>
core::Status PlayerClient::RunWithDeadline(const std::string& what, Start start) {
  std::optional<boost::system::error_code> result;
  start([&result](const boost::system::error_code& error, auto&&...) { result = error; });
  // Silence is counted in short slices, each for no more than twice what it asked: a slice that
  // took far longer was this process stopped (SIGSTOP, a stall), not the Player server silent,
  // and the data waiting in the socket is read in the next slice.
  using Clock = std::chrono::steady_clock;
  constexpr Clock::duration kSlice = std::chrono::milliseconds(50);
  Clock::duration silent{};
  while (!result && silent < timeout_) {
    const auto before = Clock::now();
    io_.restart();
    io_.run_for(std::min<Clock::duration>(kSlice, timeout_ - silent));
    silent += std::min<Clock::duration>(Clock::now() - before, 2 * kSlice);
  }
  timed_out_ = !result;
  if (!result) {  // Past the deadline: cancel, and let the handler see operation_aborted.
    boost::system::error_code ignored;
    socket_.close(ignored);
    io_.restart();
    io_.run();
    return Unavailable("Player server silent for " + std::to_string(timeout_.count()) + " ms (" +
                       what + ")");
  }
  if (*result) {
    boost::system::error_code ignored;
    socket_.close(ignored);
    return Unavailable("Player link lost (" + what + "): " + result->message());
  }
  return core::Status::Ok();
}

core::Status PlayerClient::Connect(const std::string& host, uint16_t port,
                                   std::chrono::milliseconds timeout) {
  Close();
  timeout_ = timeout;
  const std::string name = "Player server " + host + ":" + std::to_string(port);
  boost::system::error_code error;
  boost::asio::ip::tcp::resolver resolver(io_);
  const auto endpoints = resolver.resolve(host, std::to_string(port), error);
  if (error) return Unavailable("cannot resolve " + name + ": " + error.message());
  const core::Status connected = RunWithDeadline(
      "connecting", [&](auto handler) { boost::asio::async_connect(socket_, endpoints, handler); });
  if (!connected.ok()) return Unavailable("cannot connect to " + name + ": " + connected.message());
  socket_.set_option(boost::asio::ip::tcp::no_delay(true), error);
  std::array<uint8_t, kBannerSize> banner;
  RSP_RETURN_IF_ERROR(RunWithDeadline("reading the banner of " + name, [&](auto handler) {
    boost::asio::async_read(socket_, boost::asio::buffer(banner), handler);
  }));
  return CheckBanner(banner.data(), &version_);
}

void PlayerClient::Close() {
  boost::system::error_code ignored;
  if (socket_.is_open()) socket_.close(ignored);
  early_data_.clear();
}

core::Status PlayerClient::Send(uint8_t type, uint16_t interface, uint16_t index, uint8_t subtype,
                                const std::vector<uint8_t>& payload) {
  MessageHeader header;
  header.address.interface = interface;
  header.address.index = index;
  header.type = type;
  header.subtype = subtype;
  header.sequence = sequence_++;
  header.size = static_cast<uint32_t>(payload.size());
  const auto head = EncodeHeader(header);
  std::vector<uint8_t> bytes(head.begin(), head.end());
  bytes.insert(bytes.end(), payload.begin(), payload.end());
  return RunWithDeadline("sending", [&](auto handler) {
    boost::asio::async_write(socket_, boost::asio::buffer(bytes), handler);
  });
}

core::Status PlayerClient::Read(PlayerMessage* message) {
  std::array<uint8_t, kHeaderSize> head;
  RSP_RETURN_IF_ERROR(RunWithDeadline("waiting for a message", [&](auto handler) {
    boost::asio::async_read(socket_, boost::asio::buffer(head), handler);
  }));
  RSP_RETURN_IF_ERROR(DecodeHeader(head.data(), &message->header));
  if (message->header.size > kMaxPayload) {
    return core::Status::InvalidArgument("Player message claims " +
                                         std::to_string(message->header.size) + " bytes");
  }
  message->payload.resize(message->header.size);
  return RunWithDeadline("reading a message's payload", [&](auto handler) {
    boost::asio::async_read(socket_, boost::asio::buffer(message->payload), handler);
  });
}

core::Status PlayerClient::Request(uint16_t interface, uint16_t index, uint8_t subtype,
                                   const std::vector<uint8_t>& payload, PlayerMessage* reply) {
  RSP_RETURN_IF_ERROR(Send(kRequest, interface, index, subtype, payload));
  for (;;) {
    PlayerMessage message;
    RSP_RETURN_IF_ERROR(Read(&message));
    const MessageHeader& h = message.header;
    if ((h.type == kResponseAck || h.type == kResponseNack) && h.address.interface == interface &&
        h.address.index == index && h.subtype == subtype) {
      if (h.type == kResponseNack) {
        return core::Status::FailedPrecondition(
            "Player server refused request " + std::to_string(subtype) + " on interface " +
            std::to_string(interface) + ":" + std::to_string(index));
      }
      *reply = std::move(message);
      return core::Status::Ok();
    }
    if (h.type == kData) early_data_.push_back(std::move(message));
  }
}

core::Status PlayerClient::SetDataMode(uint8_t mode) {
  PlayerMessage reply;
  return Request(kInterfacePlayer, 0, kPlayerRequestDataMode, {0, 0, 0, mode}, &reply);
}

core::Status PlayerClient::Subscribe(uint16_t interface, uint16_t index, std::string* driver) {
  DeviceRequest request;
  request.address.interface = interface;
  request.address.index = index;
  request.access = kAccessOpen;
  PlayerMessage reply;
  const core::Status asked =
      Request(kInterfacePlayer, 0, kPlayerRequestDevice, EncodeDeviceRequest(request), &reply);
  // Real Player refuses (NACKs) a subscription to a device it does not have.
  if (asked.code() == core::StatusCode::kFailedPrecondition) {
    return core::Status::NotFound("Player server has no " + DeviceName(interface, index) +
                                  " device (it refused the subscription)");
  }
  RSP_RETURN_IF_ERROR(asked);
  DeviceRequest granted;
  RSP_RETURN_IF_ERROR(DecodeDeviceRequest(reply.payload, &granted));
  if (granted.access != kAccessOpen) {
    return core::Status::NotFound("Player server has no " + DeviceName(interface, index) +
                                  " device");
  }
  *driver = granted.driver_name;
  return core::Status::Ok();
}

core::Status PlayerClient::GetGeometry(uint16_t interface, uint16_t index, Geometry* geometry) {
  PlayerMessage reply;
  RSP_RETURN_IF_ERROR(Request(interface, index, kRequestGetGeometry, {}, &reply));
  if (interface == kInterfaceRanger) return DecodeRangerGeometry(reply.payload, geometry);
  return DecodeGeometry(reply.payload, geometry);
}

core::Status PlayerClient::GetRangerConfig(uint16_t index, RangerConfig* config) {
  PlayerMessage reply;
  RSP_RETURN_IF_ERROR(Request(kInterfaceRanger, index, kRangerRequestGetConfig, {}, &reply));
  return DecodeRangerConfig(reply.payload, config);
}

core::Status PlayerClient::Pull(std::vector<PlayerMessage>* data) {
  data->assign(std::make_move_iterator(early_data_.begin()),
               std::make_move_iterator(early_data_.end()));
  early_data_.clear();
  PlayerMessage ack;
  RSP_RETURN_IF_ERROR(Request(kInterfacePlayer, 0, kPlayerRequestData, {}, &ack));
  for (;;) {
    PlayerMessage message;
    RSP_RETURN_IF_ERROR(Read(&message));
    if (message.header.type == kSynch) {
      if (message.header.subtype == kSynchOverflow) ++overflows_;
      return core::Status::Ok();
    }
    if (message.header.type == kData) data->push_back(std::move(message));
  }
}

core::Status PlayerClient::NextData(PlayerMessage* data) {
  if (!early_data_.empty()) {
    *data = std::move(early_data_.front());
    early_data_.pop_front();
    return core::Status::Ok();
  }
  for (;;) {
    RSP_RETURN_IF_ERROR(Read(data));
    if (data->header.type == kData) return core::Status::Ok();
  }
}

}  // namespace rsp::clients
