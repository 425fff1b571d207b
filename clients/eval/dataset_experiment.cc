#include "clients/eval/dataset_experiment.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <limits>
#include <mutex>
#include <random>
#include <thread>
#include <tuple>

#include "proto/conversion.h"

namespace rsp::clients {
namespace {

// Follows a session live on its own thread, through outages of the link or the server (the
// watcher reconnects), until the session ends or Stop().
class LiveWatcher {
 public:
  LiveWatcher(std::shared_ptr<grpc::Channel> channel, std::string session_id, double pose_rate_hz)
      : watcher_(std::move(channel), std::move(session_id), pose_rate_hz) {
    watcher_.ReconnectFor(kFollowOutage);
    thread_ = std::thread([this] {
      status_ = watcher_.Run([this](const pb::Update& update, const WatchedMap&) {
        // The pose as first published: the causal estimate, before any revision. A team's
        // updates each carry one robot's pose.
        if (update.snapshot()) return;
        const size_t robot = update.robot_id();
        if (robot >= online_.size()) {
          online_.resize(robot + 1);
          last_time_.resize(robot + 1, -1e300);
        }
        if (!(update.robot_time() > last_time_[robot])) return;
        last_time_[robot] = update.robot_time();
        online_[robot].emplace_back(update.robot_time(), proto::FromProto(update.pose()).pose);
      });
    });
  }
  ~LiveWatcher() { Stop(); }

  void Stop() {
    watcher_.Cancel();
    if (thread_.joinable()) thread_.join();
  }
  // After Stop().
  int64_t updates() const { return watcher_.map().updates; }
  uint64_t conflated() const { return watcher_.map().conflated_updates; }
  int reconnects() const { return watcher_.reconnects(); }
  // Robot r's poses as published (robot 0 unless a team).
  Trajectory online(size_t r = 0) const { return r < online_.size() ? online_[r] : Trajectory(); }

 private:
  // How long a server may be gone (a restart, a cut link) before the watcher gives up.
  static constexpr std::chrono::minutes kFollowOutage{2};

  MapWatcher watcher_;
  grpc::Status status_;
  std::vector<double> last_time_;  // The watcher thread's own, per robot.
  std::vector<Trajectory> online_;
  std::thread thread_;  // Last: starts after the members it uses.
};

// Retries a call that failed UNAVAILABLE (a cut link) for up to ~15 s; only for calls that
// are safe to repeat.
grpc::Status Retried(const std::function<grpc::Status()>& call) {
  auto backoff = std::chrono::milliseconds(50);
  for (int attempt = 0;; ++attempt) {
    const grpc::Status status = call();
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE || attempt == 20) return status;
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, std::chrono::milliseconds(1000));
  }
}

// A creation retried as Retried does: ALREADY_EXISTS after a retry is the earlier attempt's
// session, whose reply was lost.
grpc::Status CreateRetried(const std::function<grpc::Status()>& create) {
  int attempts = 0;
  const grpc::Status created = Retried([&] {
    ++attempts;
    return create();
  });
  if (created.error_code() == grpc::StatusCode::ALREADY_EXISTS && attempts > 1) {
    return grpc::Status::OK;
  }
  return created;
}

// DeleteSession retried; NOT_FOUND after a retry is the earlier attempt's deletion.
core::Status DeleteRetried(SlamClient& client, const std::string& id) {
  int deletes = 0;
  grpc::Status deleted = Retried([&] {
    ++deletes;
    return client.DeleteSession(id);
  });
  if (deleted.error_code() == grpc::StatusCode::NOT_FOUND && deletes > 1)
    deleted = grpc::Status::OK;
  return FromGrpc(deleted, "DeleteSession");
}

// A session id of the client's own, so that a CreateSession repeated after a lost reply is
// recognised (ALREADY_EXISTS) rather than creating a second session.
std::string ProposeSessionId(const std::string& name) {
  std::random_device device;
  char suffix[17];
  std::snprintf(suffix, sizeof(suffix), "%08x%08x", device(), device());
  return name + "-" + suffix;
}

// Every pose the session published, per robot (one unless a team), in pages small enough to
// cross a poor link between cuts; DATA_LOSS if the server had to forget the oldest.
grpc::Status ReadTrajectories(SlamClient& client, const std::string& session_id, size_t robots,
                              std::vector<Trajectory>* out) {
  constexpr int kPagePoses = 2000;  // About 80 kB.
  out->assign(robots, Trajectory());
  uint64_t next = 0;
  for (;;) {
    pb::TrajectoryResponse page;
    const grpc::Status status =
        Retried([&] { return client.GetTrajectoryPage(session_id, next, kPagePoses, &page); });
    if (!status.ok()) return status;
    if (page.oldest_index() > 0) {
      return {grpc::StatusCode::DATA_LOSS,
              "the server forgot the first " + std::to_string(page.oldest_index()) + " poses"};
    }
    for (const auto& pose : page.poses()) {
      if (pose.robot_id() >= robots) {
        return {grpc::StatusCode::INTERNAL, "the trajectory names robot " +
                                                std::to_string(pose.robot_id()) + " of " +
                                                std::to_string(robots)};
      }
      (*out)[pose.robot_id()].emplace_back(
          pose.robot_time(), core::Pose2{pose.pose().x(), pose.pose().y(), pose.pose().theta()});
    }
    next = page.first_index() + static_cast<uint64_t>(page.poses_size());
    if (page.poses_size() == 0 || next >= page.total()) return grpc::Status::OK;
  }
}

}  // namespace

core::Status RunDatasetThroughServer(const Dataset& dataset, const DatasetRunOptions& options,
                                     DatasetRun* run) {
  const auto start = std::chrono::steady_clock::now();
  *run = DatasetRun();
  auto channel = MakeChannel(options.server);
  // Generous deadlines: over an emulated wireless link a call may wait out a cut.
  SlamClient client(channel, std::chrono::seconds(60));
  run->session_id =
      options.session_id.empty() ? ProposeSessionId(dataset.name) : options.session_id;
  pb::Session session;
  const grpc::Status created = CreateRetried([&] {
    if (options.map_file.empty()) {
      return client.CreateSession(run->session_id, options.config, dataset.initial_pose, &session);
    }
    pb::CreateSessionRequest request;
    request.set_session_id(run->session_id);
    *request.mutable_config() = options.config;
    proto::ToProto(dataset.initial_pose, request.mutable_initial_pose());
    request.set_mode(options.mode);
    request.set_relocalize(options.relocalize);
    return client.CreateSessionFromMap(request, options.map_file, &session);
  });
  RSP_RETURN_IF_ERROR(FromGrpc(created, "CreateSession"));
  LiveWatcher watcher(channel, run->session_id, options.watch_pose_rate_hz);

  StreamerOptions streamer_options{run->session_id, "dataset"};
  streamer_options.batch_ms = options.batch_ms;
  SensorStreamer streamer(channel, streamer_options);
  grpc::Status status;
  double reported = -1e9;
  for (const auto& message : dataset.messages) {
    status = streamer.Send(message);
    if (!status.ok()) break;
    ++run->messages;
    if (options.on_progress && message.time() >= reported + 10.0) {
      reported = message.time();
      options.on_progress(message.time());
    }
  }
  if (status.ok() && !dataset.messages.empty()) {
    // The input ends: a smoother's last full optimization runs before this is acknowledged.
    pb::SensorMessage end;
    end.set_time(dataset.messages.back().time());
    end.mutable_end_of_input();
    status = streamer.Send(end);
  }
  if (status.ok()) status = streamer.Finish();
  run->bytes_sent = streamer.bytes_sent();
  run->stream_reconnects = streamer.reconnects();
  const auto rejections = streamer.rejections();
  run->rejected = rejections.size();
  if (!rejections.empty()) {
    run->first_rejection = "sequence " + std::to_string(rejections.front().sequence()) + ": " +
                           rejections.front().message();
  }
  if (!status.ok()) {
    watcher.Stop();
    Retried([&] { return client.DeleteSession(run->session_id); });
    return FromGrpc(status, "StreamSensors");
  }

  pb::MapResponse map;
  const std::string& id = run->session_id;
  RSP_RETURN_IF_ERROR(FromGrpc(Retried([&] { return client.GetMap(id, &map); }), "GetMap"));
  RSP_RETURN_IF_ERROR(
      FromGrpc(Retried([&] { return client.GetStats(id, &run->stats); }), "GetStats"));
  std::vector<Trajectory> trajectories;
  RSP_RETURN_IF_ERROR(FromGrpc(ReadTrajectories(client, id, 1, &trajectories), "GetTrajectory"));
  run->trajectory = std::move(trajectories[0]);
  for (const auto& landmark : map.landmarks()) run->landmarks.push_back(proto::FromProto(landmark));
  run->final_pose = proto::FromProto(map.pose());
  if (!options.save_map.empty()) {
    std::string file;
    RSP_RETURN_IF_ERROR(
        FromGrpc(Retried([&] { return client.ExportMap(id, &file); }), "ExportMap"));
    std::ofstream out(options.save_map, std::ios::binary | std::ios::trunc);
    out << file;
    out.flush();
    if (!out) return core::Status::Unavailable("cannot write " + options.save_map);
  }
  if (!options.keep_session) RSP_RETURN_IF_ERROR(DeleteRetried(client, id));
  watcher.Stop();
  run->watcher_updates = watcher.updates();
  run->watcher_conflated = watcher.conflated();
  run->watcher_reconnects = watcher.reconnects();
  run->online_trajectory = watcher.online();
  run->wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return core::Status::Ok();
}

namespace {

// One message of one robot of a team, in the order they are sent: by robot time, a robot's
// own messages before its sightings at that time.
struct TeamMessage {
  double time = 0.0;
  int robot = 0;
  size_t index = 0;       // Into the robot's messages, or its sightings.
  bool sighting = false;  // A sighting of another robot.
  bool operator<(const TeamMessage& o) const {
    return std::tie(time, sighting, robot, index) < std::tie(o.time, o.sighting, o.robot, o.index);
  }
};

}  // namespace

core::Status RunTeamThroughServer(const std::vector<const Dataset*>& robots,
                                  const std::map<int, int>& team_index,
                                  const DatasetRunOptions& options, const pb::TeamConfig& team,
                                  bool sightings, std::vector<DatasetRun>* runs,
                                  int64_t* sightings_left) {
  const auto start = std::chrono::steady_clock::now();
  const size_t count = robots.size();
  runs->assign(count, DatasetRun());
  *sightings_left = 0;
  auto channel = MakeChannel(options.server);
  SlamClient client(channel, std::chrono::seconds(60));
  const std::string id =
      options.session_id.empty() ? ProposeSessionId(robots[0]->name + "-team") : options.session_id;
  pb::CreateSessionRequest request;
  request.set_session_id(id);
  *request.mutable_config() = options.config;
  *request.mutable_team() = team;
  for (size_t r = 0; r < count; ++r) {
    pb::TeamRobot* robot = r < static_cast<size_t>(team.robots_size())
                               ? request.mutable_team()->mutable_robots(r)
                               : request.mutable_team()->add_robots();
    proto::ToProto(robots[r]->initial_pose, robot->mutable_initial_pose());
  }
  pb::Session session;
  RSP_RETURN_IF_ERROR(FromGrpc(
      CreateRetried([&] { return client.CreateSession(request, &session); }), "CreateSession"));
  LiveWatcher watcher(channel, id, options.watch_pose_rate_hz);

  // Each robot's messages in its own order (a robot's messages before its sightings at a time).
  std::vector<std::vector<TeamMessage>> orders(count);
  for (size_t r = 0; r < count; ++r) {
    const int robot = static_cast<int>(r);
    for (size_t i = 0; i < robots[r]->messages.size(); ++i) {
      orders[r].push_back({robots[r]->messages[i].time(), robot, i, false});
    }
    for (size_t i = 0; sightings && i < robots[r]->robot_sightings.size(); ++i) {
      orders[r].push_back({robots[r]->robot_sightings[i].time, robot, i, true});
    }
    std::sort(orders[r].begin(), orders[r].end());
  }
  // One thread per robot, as robots stream: a stream that reconnects holds up only its own
  // robot, and the others wait for it no more than kPaceWindowS of robot time ahead (the server
  // applies the streams in robot-time order, and a robot far ahead would meet the late one's
  // sightings out of time).
  constexpr double kPaceWindowS = 0.5;
  std::mutex pace_mutex;
  std::condition_variable paced;
  std::vector<double> next_time(count, std::numeric_limits<double>::infinity());
  for (size_t r = 0; r < count; ++r) {
    if (!orders[r].empty()) next_time[r] = orders[r].front().time;
  }
  double reported = -1e9;
  std::vector<grpc::Status> statuses(count);
  std::vector<std::unique_ptr<SensorStreamer>> streamers;
  for (size_t r = 0; r < count; ++r) {
    StreamerOptions streamer_options{id, "robot-" + std::to_string(r)};
    streamer_options.batch_ms = options.batch_ms;
    streamers.push_back(std::make_unique<SensorStreamer>(channel, streamer_options));
  }
  auto stream_robot = [&](size_t r) {
    const Dataset& dataset = *robots[r];
    SensorStreamer& streamer = *streamers[r];
    grpc::Status& status = statuses[r];
    for (size_t k = 0; k < orders[r].size() && status.ok(); ++k) {
      const TeamMessage& next = orders[r][k];
      {
        std::unique_lock<std::mutex> lock(pace_mutex);
        next_time[r] = next.time;
        paced.notify_all();
        paced.wait(lock, [&] {
          return next.time <= *std::min_element(next_time.begin(), next_time.end()) + kPaceWindowS;
        });
        if (options.on_progress && next.time >= reported + 10.0) {
          reported = next.time;
          options.on_progress(next.time);
        }
      }
      pb::SensorMessage message;
      if (next.sighting) {
        const Dataset::RobotSighting& seen = dataset.robot_sightings[next.index];
        const auto observed = team_index.find(seen.robot);
        if (observed == team_index.end()) {
          std::lock_guard<std::mutex> lock(pace_mutex);
          ++*sightings_left;  // A robot outside the team.
          continue;
        }
        message.set_time(seen.time);
        pb::RobotSighting* sighting = message.mutable_robot_sightings()->add_sightings();
        sighting->set_robot_id(static_cast<uint32_t>(observed->second));
        sighting->set_range(seen.range);
        sighting->set_bearing(seen.bearing);
      } else {
        message = dataset.messages[next.index];
      }
      message.set_robot_id(static_cast<uint32_t>(r));
      status = streamer.Send(std::move(message));
      if (status.ok()) ++(*runs)[r].messages;
    }
    {
      std::lock_guard<std::mutex> lock(pace_mutex);
      next_time[r] = std::numeric_limits<double>::infinity();  // Done: waited for no more.
      paced.notify_all();
    }
    if (status.ok() && !dataset.messages.empty()) {
      pb::SensorMessage end;
      end.set_time(dataset.messages.back().time());
      end.set_robot_id(static_cast<uint32_t>(r));
      end.mutable_end_of_input();
      status = streamer.Send(end);
    }
    if (status.ok()) status = streamer.Finish();
  };
  std::vector<std::thread> threads;
  for (size_t r = 0; r < count; ++r) threads.emplace_back(stream_robot, r);
  for (auto& thread : threads) thread.join();
  grpc::Status status;
  for (const grpc::Status& robot_status : statuses) {
    if (status.ok() && !robot_status.ok()) status = robot_status;
  }
  for (size_t r = 0; r < count; ++r) {
    DatasetRun& run = (*runs)[r];
    run.session_id = id;
    run.bytes_sent = streamers[r]->bytes_sent();
    run.stream_reconnects = streamers[r]->reconnects();
    const auto rejections = streamers[r]->rejections();
    run.rejected = rejections.size();
    if (!rejections.empty()) {
      run.first_rejection = "sequence " + std::to_string(rejections.front().sequence()) + ": " +
                            rejections.front().message();
    }
  }
  if (!status.ok()) {
    watcher.Stop();
    Retried([&] { return client.DeleteSession(id); });
    return FromGrpc(status, "StreamSensors");
  }

  pb::MapResponse map;
  pb::StatsResponse stats;
  std::vector<Trajectory> trajectories;
  RSP_RETURN_IF_ERROR(FromGrpc(Retried([&] { return client.GetMap(id, &map); }), "GetMap"));
  RSP_RETURN_IF_ERROR(FromGrpc(Retried([&] { return client.GetStats(id, &stats); }), "GetStats"));
  RSP_RETURN_IF_ERROR(
      FromGrpc(ReadTrajectories(client, id, count, &trajectories), "GetTrajectory"));
  std::vector<core::LandmarkEstimate> landmarks;
  for (const auto& landmark : map.landmarks()) landmarks.push_back(proto::FromProto(landmark));
  for (size_t r = 0; r < count; ++r) {
    DatasetRun& run = (*runs)[r];
    pb::PoseResponse pose;
    RSP_RETURN_IF_ERROR(FromGrpc(
        Retried([&] { return client.GetPose(id, static_cast<uint32_t>(r), &pose); }), "GetPose"));
    run.final_pose = proto::FromProto(pose.pose());
    run.trajectory = std::move(trajectories[r]);
    run.landmarks = landmarks;
    run.stats = stats;
  }
  if (!options.keep_session) RSP_RETURN_IF_ERROR(DeleteRetried(client, id));
  watcher.Stop();
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (size_t r = 0; r < count; ++r) {
    DatasetRun& run = (*runs)[r];
    run.watcher_updates = watcher.updates();
    run.watcher_conflated = watcher.conflated();
    run.watcher_reconnects = watcher.reconnects();
    run.online_trajectory = watcher.online(r);
    run.wall_time_s = wall;
  }
  return core::Status::Ok();
}

}  // namespace rsp::clients
