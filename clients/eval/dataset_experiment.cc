#include "clients/eval/dataset_experiment.h"

#include <atomic>
#include <chrono>
#include <thread>

#include "server/api/conversion.h"

namespace rsp::clients {
namespace {

core::Status FromGrpc(const grpc::Status& status, const std::string& what) {
  if (status.ok()) return core::Status::Ok();
  return {core::StatusCode::kUnavailable, what + ": " + status.error_message() + " (code " +
                                              std::to_string(status.error_code()) + ")"};
}

// Follows a session live, watching again (from a fresh snapshot) whenever the link breaks,
// until stopped.
class LiveWatcher {
 public:
  LiveWatcher(std::shared_ptr<grpc::Channel> channel, std::string session_id, double pose_rate_hz)
      : thread_([this, channel, session_id, pose_rate_hz] {
          while (!stopping_) {
            MapWatcher watcher(channel, session_id, pose_rate_hz);
            {
              std::lock_guard<std::mutex> lock(mutex_);
              if (stopping_) break;
              current_ = &watcher;
            }
            const grpc::Status status = watcher.Run();
            {
              std::lock_guard<std::mutex> lock(mutex_);
              current_ = nullptr;
              updates_ += watcher.map().updates;
              conflated_ += watcher.map().conflated_updates;
              if (watcher.map().final || stopping_) break;
              ++reconnects_;
            }
            if (status.error_code() == grpc::StatusCode::NOT_FOUND) break;
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
          }
        }) {}
  ~LiveWatcher() { Stop(); }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
      if (current_) current_->Cancel();
    }
    if (thread_.joinable()) thread_.join();
  }
  // After Stop().
  int64_t updates() const { return updates_; }
  uint64_t conflated() const { return conflated_; }
  int reconnects() const { return reconnects_; }

 private:
  std::mutex mutex_;  // Guards current_, stopping_ and the counts while the thread runs.
  MapWatcher* current_ = nullptr;
  bool stopping_ = false;
  int64_t updates_ = 0;
  uint64_t conflated_ = 0;
  int reconnects_ = 0;
  std::thread thread_;  // Last: starts after the members it uses.
};

}  // namespace

core::Status RunDatasetThroughServer(const Dataset& dataset, const DatasetRunOptions& options,
                                     DatasetRun* run) {
  const auto start = std::chrono::steady_clock::now();
  *run = DatasetRun();
  auto channel = MakeChannel(options.server);
  // Generous deadlines: over an emulated wireless link a call may wait out a cut.
  SlamClient client(channel, std::chrono::seconds(60));
  pb::Session session;
  RSP_RETURN_IF_ERROR(FromGrpc(
      client.CreateSession(options.session_id, options.config, dataset.initial_pose, &session),
      "CreateSession"));
  run->session_id = session.session_id();
  LiveWatcher watcher(channel, run->session_id, options.watch_pose_rate_hz);

  SensorStreamer streamer(channel, {run->session_id, "dataset"});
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
  if (status.ok()) status = streamer.Finish();
  run->bytes_sent = streamer.bytes_sent();
  run->stream_reconnects = streamer.reconnects();
  run->rejected = streamer.rejections().size();
  if (!status.ok()) {
    watcher.Stop();
    client.DeleteSession(run->session_id);
    return FromGrpc(status, "StreamSensors");
  }

  pb::MapResponse map;
  RSP_RETURN_IF_ERROR(FromGrpc(client.GetMap(run->session_id, &map), "GetMap"));
  RSP_RETURN_IF_ERROR(FromGrpc(client.GetStats(run->session_id, &run->stats), "GetStats"));
  RSP_RETURN_IF_ERROR(
      FromGrpc(client.GetTrajectory(run->session_id, &run->trajectory), "GetTrajectory"));
  for (const auto& landmark : map.landmarks()) run->landmarks.push_back(api::FromProto(landmark));
  RSP_RETURN_IF_ERROR(FromGrpc(client.DeleteSession(run->session_id), "DeleteSession"));
  watcher.Stop();  // Its session's final update ends it.
  run->watcher_updates = watcher.updates();
  run->watcher_conflated = watcher.conflated();
  run->watcher_reconnects = watcher.reconnects();
  run->wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return core::Status::Ok();
}

}  // namespace rsp::clients
