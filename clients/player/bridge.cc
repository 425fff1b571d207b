#include "clients/player/bridge.h"

#include <chrono>
#include <cmath>

#include "clients/lib/rsp_client.h"
#include "clients/player/player_client.h"
#include "core/sensor/cylinder_extractor.h"
#include "server/api/conversion.h"

namespace rsp::player {
namespace {

core::Status FromGrpc(const grpc::Status& status, const std::string& what) {
  if (status.ok()) return core::Status::Ok();
  return {core::StatusCode::kUnavailable, what + ": " + status.error_message()};
}

}  // namespace

core::Status RunBridge(const BridgeOptions& options, BridgeReport* report,
                       const std::function<void(const BridgeReport&)>& on_progress) {
  const auto start = std::chrono::steady_clock::now();
  *report = BridgeReport();
  PlayerClient player;
  RSP_RETURN_IF_ERROR(player.Connect(options.player_host, options.player_port,
                                     std::chrono::milliseconds(options.player_timeout_ms)));
  report->player_version = player.server_version();
  RSP_RETURN_IF_ERROR(player.SetDataMode(options.pull ? kDataModePull : kDataModePush));
  std::string driver;
  RSP_RETURN_IF_ERROR(player.Subscribe(kInterfacePosition2d, options.position2d_index, &driver));
  RSP_RETURN_IF_ERROR(player.Subscribe(kInterfaceLaser, options.laser_index, &driver));
  Geometry laser_geometry;
  RSP_RETURN_IF_ERROR(player.GetGeometry(kInterfaceLaser, options.laser_index, &laser_geometry));

  auto channel = clients::MakeChannel(options.server);
  report->session_id = options.session_id;
  if (options.create_session) {
    rsp::v1::SessionConfig config = options.config;
    if (!config.laser().has_robot_t_sensor()) {
      auto* mount = config.mutable_laser()->mutable_robot_t_sensor();
      mount->set_x(laser_geometry.pose[0]);
      mount->set_y(laser_geometry.pose[1]);
      mount->set_theta(laser_geometry.pose[5]);
    }
    clients::SlamClient client(channel);
    rsp::v1::Session session;
    const core::Pose2 start_pose{options.initial_x, options.initial_y, options.initial_theta};
    RSP_RETURN_IF_ERROR(FromGrpc(
        client.CreateSession(options.session_id, config, start_pose, &session), "CreateSession"));
    report->session_id = session.session_id();
  }
  // Bandwidth mode extracts with exactly the session's own laser and extractor options.
  std::unique_ptr<core::CylinderExtractor> extractor;
  if (options.extract_on_robot) {
    clients::SlamClient client(channel);
    rsp::v1::Session session;
    RSP_RETURN_IF_ERROR(FromGrpc(client.GetSession(report->session_id, &session), "GetSession"));
    core::PipelineOptions pipeline;
    RSP_RETURN_IF_ERROR(api::FromProto(session.config(), &pipeline));
    extractor = std::make_unique<core::CylinderExtractor>(pipeline.laser, pipeline.extractor);
  }
  clients::SensorStreamer streamer(channel, {report->session_id, options.stream_id});

  std::optional<double> time_base, first_time;
  double last_time = 0.0;
  auto forward = [&](const PlayerMessage& message) -> core::Status {
    const MessageHeader& h = message.header;
    if (!time_base) time_base = std::floor(h.timestamp);
    const double time = h.timestamp - *time_base;
    if (!first_time) first_time = time;
    last_time = time;
    if (h.address.interface == kInterfacePosition2d && h.address.index == options.position2d_index &&
        h.subtype == kPosition2dDataState) {
      Position2dState state;
      RSP_RETURN_IF_ERROR(DecodePosition2dState(message.payload, &state));
      ++report->odometry;
      return FromGrpc(streamer.Send(api::ToProto(0, core::OdometryPose{time, {state.x, state.y, state.yaw}})),
                      "StreamSensors");
    }
    if (h.address.interface == kInterfaceLaser && h.address.index == options.laser_index &&
        (h.subtype == kLaserDataScan || h.subtype == kLaserDataScanPose)) {
      LaserScanData data;
      RSP_RETURN_IF_ERROR(DecodeLaserScan(message.payload, &data));
      core::LaserScan scan;
      scan.time = time;
      scan.angle_min = data.min_angle;
      scan.angle_increment = data.resolution;
      scan.ranges.assign(data.ranges.begin(), data.ranges.end());
      ++report->scans;
      if (!extractor) return FromGrpc(streamer.Send(api::ToProto(0, scan)), "StreamSensors");
      core::ObservationSet set;
      if (!extractor->Extract(scan, &set).ok()) {
        ++report->scans_rejected_locally;
        return core::Status::Ok();
      }
      report->observations += set.observations.size();
      return FromGrpc(streamer.Send(api::ToProto(0, set)), "StreamSensors");
    }
    return core::Status::Ok();
  };

  // Until the Player side ends (the connection closes or goes silent past the timeout).
  for (;;) {
    std::vector<PlayerMessage> round(1);
    core::Status status = options.pull ? player.Pull(&round) : player.NextData(&round[0]);
    if (!status.ok()) break;
    for (const auto& message : round) RSP_RETURN_IF_ERROR(forward(message));
    report->bytes_sent = streamer.bytes_sent();
    report->player_dropped = player.dropped();
    report->robot_seconds = last_time - first_time.value_or(last_time);
    if (on_progress) on_progress(*report);
  }
  RSP_RETURN_IF_ERROR(FromGrpc(streamer.Finish(), "StreamSensors"));
  report->bytes_sent = streamer.bytes_sent();
  report->reconnects = streamer.reconnects();
  report->rejected = streamer.rejections().size();
  report->robot_seconds = last_time - first_time.value_or(last_time);
  report->wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return core::Status::Ok();
}

}  // namespace rsp::player
