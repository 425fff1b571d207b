#include "clients/player/bridge.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <optional>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "clients/player/data_gaps.h"
#include "clients/player/player_client.h"
#include "clients/player/player_log.h"
#include "clients/player/stream_pump.h"
#include "core/sensor/extractors.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "spdlog/spdlog.h"

namespace rsp::clients {
namespace {

using clients::FromGrpc;

// Every how many scans one is sent, given how full the unacknowledged buffer is (0: none); the
// overflow policy stated in bridge.h.
int ScanStride(size_t unacked, size_t limit) {
  if (unacked >= limit) return 0;
  if (4 * unacked >= 3 * limit) return 4;
  if (2 * unacked >= limit) return 2;
  return 1;
}

// The session side of a run, whatever the input: creates or attaches to the session and
// streams odometry and scans, stamped relative to the first whole second of the input's clock.
class SessionSink {
 public:
  SessionSink(const BridgeOptions& options, BridgeReport* report,
              std::function<void(const BridgeEstimate&)> on_estimate)
      : options_(options), report_(report), on_estimate_(std::move(on_estimate)) {}

  ~SessionSink() { StopWatching(); }

  // `laser_mount` (x, y, yaw of the laser on the robot) fills an unset mount of a created session.
  core::Status Open(const std::optional<Geometry>& laser_mount) {
    channel_ = clients::MakeChannel(options_.server);
    report_->session_id = options_.session_id;
    if (options_.create_session && !options_.join) {  // A joining robot's session runs.
      rsp::v1::SessionConfig config = options_.config;
      if (!config.laser().has_robot_t_sensor() && laser_mount) {
        auto* mount = config.mutable_laser()->mutable_robot_t_sensor();
        mount->set_x(laser_mount->pose[0]);
        mount->set_y(laser_mount->pose[1]);
        mount->set_theta(laser_mount->pose[5]);
      }
      clients::SlamClient client(channel_);
      rsp::v1::Session session;
      if (options_.team) {
        // A team's first bridge creates the session; the others find it there.
        rsp::v1::CreateSessionRequest request;
        request.set_session_id(options_.session_id);
        *request.mutable_config() = config;
        *request.mutable_team() = *options_.team;
        const grpc::Status created = client.CreateSession(request, &session);
        if (created.error_code() != grpc::StatusCode::ALREADY_EXISTS) {
          RSP_RETURN_IF_ERROR(FromGrpc(created, "CreateSession"));
          report_->session_id = session.session_id();
        }
      } else {
        const core::Pose2 start_pose{options_.initial_x, options_.initial_y,
                                     options_.initial_theta};
        RSP_RETURN_IF_ERROR(
            FromGrpc(client.CreateSession(options_.session_id, config, start_pose, &session),
                     "CreateSession"));
        report_->session_id = session.session_id();
      }
    }
    // The session's own config decides what the robot sends: bandwidth mode extracts with
    // exactly its laser and extractor options; intensities go along only for an extractor that
    // reads them (they would double a raw scan's size).
    clients::SlamClient client(channel_);
    rsp::v1::Session session;
    RSP_RETURN_IF_ERROR(FromGrpc(client.GetSession(report_->session_id, &session), "GetSession"));
    uint32_t robots = std::max(1, session.team().robots_size());
    bool join = false;
    if (options_.join) {
      if (!session.has_team()) {
        return core::Status::InvalidArgument("--join: session '" + report_->session_id +
                                             "' estimates one robot; robots join a team session");
      }
      rsp::v1::StatsResponse stats;  // The robots it has now, joined ones too.
      RSP_RETURN_IF_ERROR(FromGrpc(client.GetStats(report_->session_id, &stats), "GetStats"));
      robots = static_cast<uint32_t>(stats.team().robots_size());
      join = options_.robot_id >= robots;
      if (options_.robot_id > robots) {
        return core::Status::InvalidArgument(
            "--join --robot-id " + std::to_string(options_.robot_id) + ": session '" +
            report_->session_id + "' has " + std::to_string(robots) +
            " robot(s); the next to join is " + std::to_string(robots));
      }
      robots += join;
    }
    if (options_.robot_id >= robots) {
      return core::Status::InvalidArgument("--robot-id " + std::to_string(options_.robot_id) +
                                           ": session '" + report_->session_id + "' hosts " +
                                           std::to_string(robots) + " robot(s), ids from 0");
    }
    core::PipelineOptions pipeline;
    RSP_RETURN_IF_ERROR(proto::FromProto(session.config(), &pipeline));
    send_intensities_ = std::any_of(
        pipeline.extractors.begin(), pipeline.extractors.end(), [](const auto& extractor) {
          return std::holds_alternative<core::ReflectorExtractorOptions>(extractor);
        });
    if (options_.extract_on_robot) {
      extractor_ = core::MakeFeatureExtractor(pipeline.laser, pipeline.extractors,
                                              pipeline.fuse_detections_within_m);
    }
    clients::StreamerOptions streamer;
    streamer.session_id = report_->session_id;
    // A team's robots each stream on their own: their sequences are their own.
    streamer.stream_id = options_.robot_id == 0
                             ? options_.stream_id
                             : options_.stream_id + "-robot-" + std::to_string(options_.robot_id);
    streamer.max_unacked = options_.max_unacked;
    streamer.batch_ms = std::chrono::milliseconds(options_.batch_ms);
    streamer.interpolated_scans = pipeline.scan_timing == core::ScanTiming::kInterpolate;
    streamer.max_reconnects = options_.max_reconnects;
    // Its own thread sends: a reconnect never stops the reading of Player (the queue holds as
    // many messages again as the link may leave unacknowledged).
    pump_ = std::make_unique<StreamPump>(
        std::make_unique<clients::SensorStreamer>(channel_, streamer), options_.max_unacked);
    pending_join_ = join;
    if (on_estimate_) StartWatching();
    return core::Status::Ok();
  }

  core::Status Odometry(double timestamp, const Position2dState& state) {
    const double time = RobotTime(timestamp);
    RSP_RETURN_IF_ERROR(JoinFirst(time));
    ++report_->odometry;
    return FromGrpc(pump_->Push(Ours(proto::ToProto(
                        0, core::OdometryPose{time, {state.x, state.y, state.yaw}}))),
                    "StreamSensors");
  }

  // `thin`: apply the overflow policy (a real-time input); otherwise wait for the link.
  core::Status Scan(double timestamp, const LaserScanData& data, bool thin) {
    const double time = RobotTime(timestamp);
    RSP_RETURN_IF_ERROR(JoinFirst(time));
    ++report_->scans;
    if (thin) {
      const int stride = ScanStride(pump_->backlog(), options_.max_unacked);
      if (stride == 0 || report_->scans % stride != 0) {
        ++report_->scans_thinned;
        return core::Status::Ok();
      }
    }
    core::LaserScan scan;
    scan.time = time;
    scan.angle_min = data.min_angle;
    scan.angle_increment = data.resolution;
    scan.ranges.assign(data.ranges.begin(), data.ranges.end());
    if (send_intensities_ && data.intensity.size() == data.ranges.size()) {
      scan.intensities.assign(data.intensity.begin(), data.intensity.end());
    }
    uint64_t sequence = 0;
    if (!extractor_) {
      const grpc::Status pushed = pump_->Push(Ours(proto::ToProto(0, scan)), &sequence);
      scan_sequences_.push_back(sequence);
      return FromGrpc(pushed, "StreamSensors");
    }
    core::ObservationSet set;
    if (!extractor_->Extract(scan, &set).ok()) {
      ++report_->scans_rejected_locally;
      return core::Status::Ok();
    }
    report_->observations += set.observations.size();
    const grpc::Status pushed = pump_->Push(Ours(proto::ToProto(0, set)), &sequence);
    scan_sequences_.push_back(sequence);
    return FromGrpc(pushed, "StreamSensors");
  }

  void UpdateReport() {
    report_->bytes_sent = pump_->bytes_sent();
    report_->robot_seconds = last_time_ - first_time_.value_or(last_time_);
  }

  core::Status Finish() {
    RSP_RETURN_IF_ERROR(FromGrpc(pump_->Finish(), "StreamSensors"));
    UpdateReport();
    report_->bytes_sent = pump_->streamer().bytes_sent();
    report_->reconnects = pump_->streamer().reconnects();
    const auto rejections = pump_->streamer().rejections();
    report_->rejected = rejections.size();
    for (const auto& rejection : rejections) {  // Sequences are sent in increasing order.
      report_->scans_rejected +=
          std::binary_search(scan_sequences_.begin(), scan_sequences_.end(), rejection.sequence());
    }
    if (!rejections.empty()) {
      report_->first_rejection = "sequence " + std::to_string(rejections.front().sequence()) +
                                 ": " + rejections.front().message();
    }
    StopWatching();
    if (!on_estimate_) return core::Status::Ok();
    // The watcher thins pose-only updates; the final estimate is one unary read.
    clients::SlamClient client(channel_);
    rsp::v1::MapResponse map;
    grpc::Status read = client.GetMap(report_->session_id, &map);
    rsp::v1::PoseResponse pose;  // This robot's (the map's is the last to move, in a team).
    if (read.ok()) read = client.GetPose(report_->session_id, options_.robot_id, &pose);
    if (read.error_code() == grpc::StatusCode::NOT_FOUND && last_watched_) {
      // Everything was acknowledged and the session's owner (an evaluation, say) has already
      // deleted it: the estimate is the last one watched, its final update.
      spdlog::info("session '{}' was deleted after the run; final estimate from its watcher",
                   report_->session_id);
      report_->estimate = *last_watched_;
      on_estimate_(*last_watched_);
      return core::Status::Ok();
    }
    RSP_RETURN_IF_ERROR(FromGrpc(read, "GetMap"));
    BridgeEstimate estimate;
    estimate.robot_time = pose.robot_time();
    estimate.applied_messages = map.applied_messages();
    SetPose(proto::FromProto(pose.pose()), pose.own_frame(), &estimate);
    for (const auto& landmark : map.landmarks()) {
      (landmark.status() == rsp::v1::LANDMARK_CONFIRMED ? estimate.confirmed_landmarks
                                                        : estimate.tentative_landmarks)++;
    }
    report_->estimate = estimate;
    on_estimate_(estimate);
    return core::Status::Ok();
  }

 private:
  void StartWatching() {
    watcher_ = std::make_unique<clients::MapWatcher>(channel_, report_->session_id, 2.0);
    watch_thread_ = std::thread([this] {
      watcher_->Run([this](const rsp::v1::Update& update, const clients::WatchedMap& map) {
        // This robot's pose: the update's when it is ours, else the snapshot's (or a merged
        // update's) entry for it; an update of another robot's pose brings only the map.
        BridgeEstimate estimate = last_watched_.value_or(BridgeEstimate());
        for (const auto& robot : update.robots()) {
          if (robot.robot_id() != options_.robot_id) continue;
          estimate.robot_time = robot.robot_time();
          SetPose(proto::FromProto(robot.pose()), robot.own_frame(), &estimate);
        }
        if (update.robot_id() == options_.robot_id) {  // Newer than its `robots` entry.
          estimate.robot_time = map.robot_time;
          SetPose(map.pose, update.own_frame(), &estimate);
        }
        estimate.applied_messages = map.applied_messages;
        estimate.confirmed_landmarks = estimate.tentative_landmarks = 0;
        for (const auto& [id, landmark] : map.landmarks) {
          (landmark.status == core::LandmarkStatus::kConfirmed ? estimate.confirmed_landmarks
                                                               : estimate.tentative_landmarks)++;
        }
        last_watched_ = estimate;  // Only this thread writes it until StopWatching joins.
        on_estimate_(estimate);
      });
    });
  }

  void StopWatching() {
    if (!watcher_) return;
    watcher_->Cancel();
    if (watch_thread_.joinable()) watch_thread_.join();
    watcher_.reset();
  }

  // A message of this bridge's robot.
  rsp::v1::SensorMessage Ours(rsp::v1::SensorMessage message) const {
    message.set_robot_id(options_.robot_id);
    return message;
  }

  // A joining robot's first message is its join, at the time of its first data.
  core::Status JoinFirst(double time) {
    if (!pending_join_) return core::Status::Ok();
    pending_join_ = false;
    rsp::v1::SensorMessage join;
    join.set_time(time);
    rsp::v1::TeamRobot* robot = join.mutable_join_team();
    proto::ToProto(core::Pose2{options_.initial_x, options_.initial_y, options_.initial_theta},
                   robot->mutable_initial_pose());
    robot->set_unknown_start(options_.join_unknown_start);
    return FromGrpc(pump_->Push(Ours(std::move(join))), "StreamSensors (join_team)");
  }

  static void SetPose(const core::PoseEstimate& pose, bool own_frame, BridgeEstimate* out) {
    out->pose = pose.pose;
    out->sigma = pose.covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
    out->own_frame = own_frame;
  }

  double RobotTime(double timestamp) {
    if (!time_base_) time_base_ = options_.time_base.value_or(std::floor(timestamp));
    const double time = timestamp - *time_base_;
    if (!first_time_) first_time_ = time;
    last_time_ = time;
    return time;
  }

  const BridgeOptions& options_;
  BridgeReport* report_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<core::FeatureExtractor> extractor_;
  bool send_intensities_ = false;  // The session has an extractor that reads them.
  std::unique_ptr<StreamPump> pump_;
  bool pending_join_ = false;  // The stream's first message is to be the join (options_.join).
  std::optional<double> time_base_, first_time_;
  double last_time_ = 0.0;
  std::vector<uint64_t> scan_sequences_;  // Of the scans sent, to tell their rejections apart.
  std::function<void(const BridgeEstimate&)> on_estimate_;
  std::unique_ptr<clients::MapWatcher> watcher_;
  std::optional<BridgeEstimate> last_watched_;  // Written by the watch thread, read after join.
  std::thread watch_thread_;
};

uint16_t LaserInterface(const BridgeOptions& options) {
  return options.ranger ? kInterfaceRanger : kInterfaceLaser;
}

// Connects to Player, sets the data mode, subscribes to both devices, reads the laser geometry
// (and, for a ranger, its scan configuration).
core::Status ConnectPlayer(const BridgeOptions& options, PlayerClient* player,
                           Geometry* laser_geometry, RangerConfig* ranger_config,
                           Geometry* robot_geometry) {
  RSP_RETURN_IF_ERROR(player->Connect(options.player_host, options.player_port,
                                      std::chrono::milliseconds(options.player_timeout_ms)));
  RSP_RETURN_IF_ERROR(player->SetDataMode(options.pull ? kDataModePull : kDataModePush));
  // The laser first: Player's readlog starts playback at the first subscription, and a scan
  // missed at the start is a scan lost (a missed first odometry pose costs nothing: poses are
  // absolute, the next one carries its motion).
  std::string driver;
  RSP_RETURN_IF_ERROR(player->Subscribe(LaserInterface(options), options.laser_index, &driver));
  RSP_RETURN_IF_ERROR(player->Subscribe(kInterfacePosition2d, options.position2d_index, &driver));
  RSP_RETURN_IF_ERROR(
      player->GetGeometry(kInterfacePosition2d, options.position2d_index, robot_geometry));
  RSP_RETURN_IF_ERROR(
      player->GetGeometry(LaserInterface(options), options.laser_index, laser_geometry));
  if (!options.ranger) return core::Status::Ok();
  RSP_RETURN_IF_ERROR(player->GetRangerConfig(options.laser_index, ranger_config));
  if (!(ranger_config->angular_res > 0.0)) {
    return core::Status::FailedPrecondition("ranger:" + std::to_string(options.laser_index) +
                                            " reports no angular resolution");
  }
  return core::Status::Ok();
}

// After a lost link: retries ConnectPlayer with backoff until `deadline`.
std::unique_ptr<PlayerClient> ReconnectPlayer(const BridgeOptions& options,
                                              const Geometry& laser_geometry,
                                              std::chrono::steady_clock::time_point deadline,
                                              int* attempts) {
  using Clock = std::chrono::steady_clock;
  auto backoff = std::chrono::milliseconds(100);
  *attempts = 0;
  while (Clock::now() < deadline) {
    std::this_thread::sleep_for(
        std::min<Clock::duration>(backoff, std::max<Clock::duration>(deadline - Clock::now(), {})));
    backoff = std::min(2 * backoff, std::chrono::milliseconds(1000));
    ++*attempts;
    auto player = std::make_unique<PlayerClient>();
    Geometry geometry;
    RangerConfig config;
    Geometry robot;
    const core::Status status = ConnectPlayer(options, player.get(), &geometry, &config, &robot);
    if (!status.ok()) {
      spdlog::debug("Player reconnect attempt {} failed: {}", *attempts, status.message());
      continue;
    }
    if (geometry.pose != laser_geometry.pose) {
      spdlog::warn(
          "Player laser:{} geometry changed across the reconnect; the session keeps the "
          "mount it was created with",
          options.laser_index);
    }
    return player;
  }
  return nullptr;
}

core::Status RunFromPlayer(const BridgeOptions& options, BridgeReport* report,
                           const std::function<void(const BridgeReport&)>& on_progress,
                           const std::function<void(const BridgeEstimate&)>& on_estimate) {
  auto player = std::make_unique<PlayerClient>();
  Geometry laser_geometry;
  RangerConfig ranger_config;
  RSP_RETURN_IF_ERROR(ConnectPlayer(options, player.get(), &laser_geometry, &ranger_config,
                                    &report->robot_geometry));
  report->player_version = player->server_version();
  SessionSink sink(options, report, on_estimate);
  RSP_RETURN_IF_ERROR(sink.Open(laser_geometry));

  DataGaps odometry_gaps, scan_gaps;  // What Player lost for us, counted from the data.
  auto forward = [&](const PlayerMessage& message) -> core::Status {
    const MessageHeader& h = message.header;
    if (h.address.interface == kInterfacePosition2d &&
        h.address.index == options.position2d_index && h.subtype == kPosition2dDataState) {
      Position2dState state;
      RSP_RETURN_IF_ERROR(DecodePosition2dState(message.payload, &state));
      odometry_gaps.Add(h.timestamp);
      return sink.Odometry(h.timestamp, state);
    }
    if (h.address.interface == kInterfaceLaser && h.address.index == options.laser_index &&
        (h.subtype == kLaserDataScan || h.subtype == kLaserDataScanPose)) {
      LaserScanData data;
      RSP_RETURN_IF_ERROR(DecodeLaserScan(message.payload, &data));
      scan_gaps.Add(h.timestamp, data.id);
      return sink.Scan(h.timestamp, data, /*thin=*/true);
    }
    if (options.ranger && h.address.interface == kInterfaceRanger &&
        h.address.index == options.laser_index && h.subtype == kRangerDataRange) {
      std::vector<double> ranges;
      RSP_RETURN_IF_ERROR(DecodeRangerRanges(message.payload, &ranges));
      LaserScanData data;
      data.min_angle = static_cast<float>(ranger_config.min_angle);
      data.resolution = static_cast<float>(ranger_config.angular_res);
      data.max_range = static_cast<float>(ranger_config.max_range);
      data.ranges.assign(ranges.begin(), ranges.end());
      scan_gaps.Add(h.timestamp);
      return sink.Scan(h.timestamp, data, /*thin=*/true);
    }
    return core::Status::Ok();
  };

  // Until the Player side ends: the connection closes or goes silent past the timeout, and
  // (with player_reconnect_s) no data comes back for that long, reconnected or not.
  using Clock = std::chrono::steady_clock;
  uint64_t overflows_before = 0;  // On earlier Player connections.
  bool lost = false;              // Since lost_since, no data.
  Clock::time_point lost_since;
  for (;;) {
    std::vector<PlayerMessage> round(1);
    core::Status status = options.pull ? player->Pull(&round) : player->NextData(&round[0]);
    if (status.ok()) {
      if (lost && !round.empty()) {  // Back only once data flows again.
        lost = false;
        ++report->player_reconnects;
        spdlog::info("Player link back: data again on position2d:{} and {}:{}",
                     options.position2d_index, options.ranger ? "ranger" : "laser",
                     options.laser_index);
      }
      for (const auto& message : round) RSP_RETURN_IF_ERROR(forward(message));
      sink.UpdateReport();
      report->player_overflows = overflows_before + player->overflows();
      report->odometry_missing = odometry_gaps.missing();
      report->scans_missing = scan_gaps.missing();
      report->largest_gap_s = std::max(odometry_gaps.largest_gap_s(), scan_gaps.largest_gap_s());
      if (on_progress) on_progress(*report);
      continue;
    }
    report->end = player->timed_out() ? BridgeEnd::kPlayerSilent : BridgeEnd::kPlayerClosed;
    report->end_reason = status.message();
    if (options.player_reconnect_s <= 0.0) {
      spdlog::info("Player link ended ({}): the run ends", status.message());
      break;
    }
    if (!lost) {
      lost = true;
      lost_since = Clock::now();
      spdlog::warn("Player link lost ({}); reconnecting for up to {:.1f} s", status.message(),
                   options.player_reconnect_s);
    }
    overflows_before += player->overflows();
    odometry_gaps.Restart();  // What the reconnect misses is not a loss by the server.
    scan_gaps.Restart();
    const auto deadline =
        lost_since + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(options.player_reconnect_s));
    int attempts = 0;
    player = ReconnectPlayer(options, laser_geometry, deadline, &attempts);
    if (!player) {
      spdlog::info("no Player data for {:.1f} s ({} reconnect attempts): the run ends",
                   options.player_reconnect_s, attempts);
      break;
    }
    spdlog::debug("Player reconnected after {} attempt(s); resubscribed, waiting for data",
                  attempts);
  }
  RSP_RETURN_IF_ERROR(sink.Finish());
  if (report->player_lost_data() && !options.allow_loss) {
    return {core::StatusCode::kDataLoss, DescribePlayerLoss(*report) +
                                             "; the session has the rest (--allow-loss accepts "
                                             "such a run)"};
  }
  return core::Status::Ok();
}

core::Status RunFromLog(const BridgeOptions& options, BridgeReport* report,
                        const std::function<void(const BridgeReport&)>& on_progress,
                        const std::function<void(const BridgeEstimate&)>& on_estimate) {
  auto open = [&](std::ifstream* in) -> core::Status {
    in->open(options.log_path);
    if (!*in) return core::Status::InvalidArgument("cannot open log file " + options.log_path);
    return core::Status::Ok();
  };
  // First pass: the laser's geometry, if the log has it before its first scan.
  std::optional<Geometry> laser_mount;
  {
    std::ifstream in;
    RSP_RETURN_IF_ERROR(open(&in));
    PlayerLogReader reader(&in);
    while (auto entry = reader.Next()) {
      if (entry->address.interface != kInterfaceLaser ||
          entry->address.index != options.laser_index) {
        continue;
      }
      if (const auto* geometry = std::get_if<Geometry>(&entry->payload)) laser_mount = *geometry;
      break;  // Geometry after the first scan would come too late for the session anyway.
    }
    RSP_RETURN_IF_ERROR(reader.status());
  }
  SessionSink sink(options, report, on_estimate);
  RSP_RETURN_IF_ERROR(sink.Open(laser_mount));

  std::ifstream in;
  RSP_RETURN_IF_ERROR(open(&in));
  PlayerLogReader reader(&in);
  const auto wall_start = std::chrono::steady_clock::now();
  std::optional<double> log_start;
  const bool realtime = options.log_speed > 0.0;
  while (auto entry = reader.Next()) {
    if (!log_start) log_start = entry->time;
    if (realtime) {
      std::this_thread::sleep_until(
          wall_start +
          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
              std::chrono::duration<double>((entry->time - *log_start) / options.log_speed)));
    }
    const DeviceAddress& address = entry->address;
    if (address.interface == kInterfacePosition2d && address.index == options.position2d_index) {
      if (const auto* state = std::get_if<Position2dState>(&entry->payload)) {
        RSP_RETURN_IF_ERROR(sink.Odometry(entry->time, *state));
      }
    } else if (address.interface == kInterfaceLaser && address.index == options.laser_index) {
      if (const auto* scan = std::get_if<LaserScanData>(&entry->payload)) {
        RSP_RETURN_IF_ERROR(sink.Scan(entry->time, *scan, realtime));
      } else if (const auto* posed = std::get_if<LaserScanWithPose>(&entry->payload)) {
        RSP_RETURN_IF_ERROR(sink.Scan(entry->time, posed->scan, realtime));
      }
    }
    sink.UpdateReport();
    if (on_progress) on_progress(*report);
  }
  RSP_RETURN_IF_ERROR(reader.status());
  report->player_version = reader.player_version();
  report->log_lines_skipped = reader.lines_skipped();
  report->end = BridgeEnd::kLogEnded;
  return sink.Finish();
}

}  // namespace

std::string DescribePlayerLoss(const BridgeReport& report) {
  if (!report.player_lost_data()) return "";
  std::string text = "Player lost data for the bridge: ";
  const uint64_t missing = report.odometry_missing + report.scans_missing;
  if (missing > 0) {
    text += fmt::format(
        "{} messages missing by the gaps in its data ({} odometry, {} scans; the longest gap "
        "{:.2f} s)",
        missing, report.odometry_missing, report.scans_missing, report.largest_gap_s);
  }
  if (report.player_overflows > 0) {
    text += fmt::format(
        "{}{} PULL round(s) with OVERFLOW (its queue was full; Player says only that some were "
        "dropped)",
        missing > 0 ? ", and " : "", report.player_overflows);
  }
  return text;
}

core::Status RunBridge(const BridgeOptions& options, BridgeReport* report,
                       const std::function<void(const BridgeReport&)>& on_progress,
                       const std::function<void(const BridgeEstimate&)>& on_estimate) {
  const auto start = std::chrono::steady_clock::now();
  *report = BridgeReport();
  const core::Status status = options.log_path.empty()
                                  ? RunFromPlayer(options, report, on_progress, on_estimate)
                                  : RunFromLog(options, report, on_progress, on_estimate);
  report->wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return status;
}

}  // namespace rsp::clients
