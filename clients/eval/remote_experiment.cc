#include "clients/eval/remote_experiment.h"

#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "proto/config_options.h"
#include "proto/conversion.h"

namespace rsp::clients {
namespace {

void FillStageTime(const pb::StageStats& stats, core::StageTime* stage) {
  stage->count = static_cast<int64_t>(stats.count());
  stage->total_s = stats.mean_ms() * 1e-3 * static_cast<double>(stats.count());
  stage->max_s = stats.max_ms() * 1e-3;
}

// Watches a session on its own thread and records the first pose it hears of at every robot time
// (with every_pose, those of updates its queue merged too).
class PoseRecorder {
 public:
  PoseRecorder(std::shared_ptr<grpc::Channel> channel, const std::string& session_id)
      : watcher_(std::move(channel), session_id, 0.0, /*every_pose=*/true) {
    watcher_.ReconnectFor(std::chrono::minutes(2));  // Through a restart of the server.
    thread_ = std::thread([this] {
      watcher_.Run([this](const pb::Update& update, const WatchedMap& map) {
        std::lock_guard<std::mutex> lock(mutex_);
        // The first pose heard at a time is the online estimate; a later one at the same time
        // is a revision (a smoother's final optimization at the last scan's time).
        for (const auto& passed : update.passed_poses()) {
          poses_.emplace(passed.robot_time(), proto::FromProto(passed.pose()));
        }
        poses_.emplace(map.robot_time, map.pose.pose);
        applied_ = map.applied_messages;
        attached_ = true;
        changed_.notify_all();
      });
      std::lock_guard<std::mutex> lock(mutex_);
      attached_ = true;  // Ended (or failed) before any update: nobody should wait for it.
      changed_.notify_all();
    });
  }
  ~PoseRecorder() {
    watcher_.Cancel();
    Join();
  }

  // Waits for the watcher's snapshot, so that it sees every step after this.
  void WaitAttached() {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, std::chrono::seconds(10), [&] { return attached_; });
  }
  uint64_t applied() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return applied_;
  }
  void Cancel() { watcher_.Cancel(); }
  void Join() {
    if (thread_.joinable()) thread_.join();
  }
  // After Join().
  const std::map<double, core::Pose2>& poses() const { return poses_; }
  const WatchedMap& map() const { return watcher_.map(); }
  int reconnects() const { return watcher_.reconnects(); }

 private:
  MapWatcher watcher_;
  mutable std::mutex mutex_;  // Guards poses_, applied_ and attached_ while the thread runs.
  std::condition_variable changed_;
  std::map<double, core::Pose2> poses_;
  uint64_t applied_ = 0;
  bool attached_ = false;
  std::thread thread_;
};

// Creates the experiment's session from `options` and attaches a recorder that holds its
// snapshot, so that it sees every step sent after this.
core::Status OpenSession(const RemoteOptions& remote, const core::Scenario& scenario,
                         const core::PipelineOptions& options,
                         const std::shared_ptr<grpc::Channel>& channel, SlamClient* client,
                         RemoteFacts* facts, std::unique_ptr<PoseRecorder>* recorder) {
  pb::SessionConfig config;
  proto::ToProto(options, &config);
  pb::Session session;
  RSP_RETURN_IF_ERROR(
      FromGrpc(client->CreateSession(remote.session_id, config, scenario.initial_pose, &session),
               "CreateSession"));
  facts->session_id = session.session_id();
  *recorder = std::make_unique<PoseRecorder>(channel, session.session_id());
  (*recorder)->WaitAttached();
  return core::Status::Ok();
}

// Reads the final map and stats, ends the watcher (deleting the session unless kept) and scores
// the estimate at the truth samples the watcher saw (within `time_tolerance` seconds).
core::Status Finish(const RemoteOptions& remote, const core::Scenario& scenario, SlamClient& client,
                    const std::string& session_id, PoseRecorder* recorder,
                    std::vector<core::TrajectorySample> expected, double time_tolerance,
                    core::ExperimentResult* result, RemoteFacts* facts) {
  pb::MapResponse map;
  pb::StatsResponse stats;
  std::vector<pb::TimedPose> trajectory;  // Fills what the watcher missed (an outage, conflation).
  RSP_RETURN_IF_ERROR(FromGrpc(client.GetMap(session_id, &map), "GetMap"));
  RSP_RETURN_IF_ERROR(FromGrpc(client.GetStats(session_id, &stats), "GetStats"));
  RSP_RETURN_IF_ERROR(FromGrpc(client.GetTrajectory(session_id, &trajectory), "GetTrajectory"));
  if (remote.keep_session) {
    // Let the watcher catch up with everything applied, then leave.
    for (int k = 0; k < 2000 && recorder->applied() < map.applied_messages(); ++k) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    recorder->Cancel();
  } else {
    RSP_RETURN_IF_ERROR(FromGrpc(client.DeleteSession(session_id), "DeleteSession"));
  }
  recorder->Join();  // Ends with the session's final update (or the cancel).
  facts->watcher_updates = recorder->map().updates;
  facts->conflated_updates = recorder->map().conflated_updates;
  facts->watcher_reconnects = recorder->reconnects();
  std::map<double, core::Pose2> published;
  for (const auto& pose : trajectory) published[pose.robot_time()] = proto::FromProto(pose.pose());
  // The estimate at a time, within the tolerance: as the watcher heard it, else as published.
  auto find = [time_tolerance](const std::map<double, core::Pose2>& poses, double t) {
    auto it = poses.lower_bound(t - time_tolerance);
    return it == poses.end() || it->first > t + time_tolerance ? nullptr : &it->second;
  };
  // Score at the scan ticks (a conflated or reconnecting watcher may have skipped some).
  for (auto& sample : expected) {
    const core::Pose2* estimate = find(recorder->poses(), sample.time);
    if (!estimate && (estimate = find(published, sample.time))) ++facts->samples_from_trajectory;
    if (!estimate) continue;
    sample.estimate = *estimate;
    result->samples.push_back(sample);
  }
  facts->expected_samples = expected.size();
  facts->missed_samples = expected.size() - result->samples.size();
  result->final_estimate.time = map.robot_time();
  result->final_estimate.pose = proto::FromProto(map.pose());
  for (const auto& landmark : map.landmarks()) {
    result->final_estimate.landmarks.push_back(proto::FromProto(landmark));
  }
  core::ScoreExperiment(scenario, result);
  for (const auto& stage : stats.stages()) {
    core::StageTimes& t = result->stage_times;
    if (stage.stage() == "extraction") FillStageTime(stage, &t.extraction);
    if (stage.stage() == "prediction") FillStageTime(stage, &t.prediction);
    if (stage.stage() == "association") FillStageTime(stage, &t.association);
    if (stage.stage() == "update") FillStageTime(stage, &t.update);
    if (stage.stage() == "maintenance") FillStageTime(stage, &t.maintenance);
  }
  result->counts.scans = static_cast<int64_t>(stats.scans());
  result->counts.odometry = static_cast<int64_t>(stats.odometry());
  result->counts.observations = static_cast<int64_t>(stats.observations());
  result->counts.rejected_inputs = static_cast<int64_t>(stats.rejected_messages());
  result->counts.matched = static_cast<int64_t>(stats.matched_observations());
  result->maintenance.promoted = static_cast<int64_t>(stats.landmarks_promoted());
  result->maintenance.dropped_tentative = static_cast<int64_t>(stats.tentative_dropped());
  result->maintenance.dropped_confirmed = static_cast<int64_t>(stats.landmarks_dropped());
  result->maintenance.merged = static_cast<int64_t>(stats.landmarks_merged());
  result->maintenance.merges_refused = static_cast<int64_t>(stats.landmark_merges_refused());
  result->maintenance.largest_merge_correction_m = stats.largest_merge_correction_m();
  result->consistency = proto::FromProto(stats.consistency());
  if (stats.has_calibration()) result->calibration = proto::FromProto(stats.calibration());
  if (stats.has_pose_particles()) result->pose_particles = stats.pose_particles();
  return core::Status::Ok();
}

}  // namespace

core::Status RunRemoteExperiment(const RemoteOptions& remote, const core::Scenario& scenario,
                                 const core::SimulatorOptions& simulator,
                                 const core::PipelineOptions& options, uint64_t seed,
                                 core::ExperimentResult* result, RemoteFacts* facts) {
  RSP_RETURN_IF_ERROR(simulator.Validate());
  const auto start = std::chrono::steady_clock::now();
  auto channel = MakeChannel(remote.server);
  SlamClient client(channel);
  std::unique_ptr<PoseRecorder> recorder;
  RSP_RETURN_IF_ERROR(OpenSession(remote, scenario, options, channel, &client, facts, &recorder));

  *result = core::ExperimentResult();
  StreamerOptions streamer_options{facts->session_id, "eval-robot"};
  streamer_options.batch_ms = remote.batch_ms;
  SensorStreamer streamer(channel, streamer_options);
  core::Simulator sim(scenario, simulator, seed);
  core::SimulationStep step;
  core::DeadReckoning dead_reckoning(scenario.initial_pose);
  std::vector<core::TrajectorySample> expected;  // Truth at each scan tick; estimate filled later.
  core::Pose2 previous_truth = scenario.initial_pose;
  grpc::Status stream_status;
  while (stream_status.ok() && sim.Next(&step)) {
    if (remote.realtime) {
      std::this_thread::sleep_until(start + std::chrono::duration<double>(step.time));
    }
    result->distance_m += (step.true_pose.translation() - previous_truth.translation()).norm();
    previous_truth = step.true_pose;
    const core::Pose2 dead_reckoned = dead_reckoning.Track(step.odometry.pose);
    if (step.scan) {
      stream_status = streamer.Send(proto::ToProto(0, *step.scan));
      expected.push_back({step.time, {}, step.true_pose, dead_reckoned});
    }
    if (stream_status.ok()) stream_status = streamer.Send(proto::ToProto(0, step.odometry));
    result->duration_s = step.time;
  }
  if (stream_status.ok()) {  // As in process: a smoother's last full optimization.
    pb::SensorMessage end;
    end.set_time(result->duration_s);
    end.mutable_end_of_input();
    stream_status = streamer.Send(end);
  }
  if (stream_status.ok()) stream_status = streamer.Finish();
  if (!stream_status.ok()) return FromGrpc(stream_status, "StreamSensors");
  facts->bytes_sent = streamer.bytes_sent();
  facts->reconnects = streamer.reconnects();
  facts->rejected = streamer.rejections().size();

  RSP_RETURN_IF_ERROR(Finish(remote, scenario, client, facts->session_id, recorder.get(), expected,
                             0.0, result, facts));
  result->wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return core::Status::Ok();
}

core::Status RunExternalRobotExperiment(const RemoteOptions& remote, const core::Scenario& scenario,
                                        const core::SimulatorOptions& simulator,
                                        const core::PipelineOptions& options, uint64_t seed,
                                        double timeout_s,
                                        const std::function<void(const std::string&)>& on_ready,
                                        core::ExperimentResult* result, RemoteFacts* facts) {
  RSP_RETURN_IF_ERROR(simulator.Validate());
  const auto start = std::chrono::steady_clock::now();
  *result = core::ExperimentResult();

  // The ground truth of the run the robot will send (the simulator is deterministic).
  std::vector<core::TrajectorySample> expected;
  uint64_t messages = 0;
  {
    core::Simulator sim(scenario, simulator, seed);
    core::SimulationStep step;
    core::DeadReckoning dead_reckoning(scenario.initial_pose);
    core::Pose2 previous_truth = scenario.initial_pose;
    while (sim.Next(&step)) {
      result->distance_m += (step.true_pose.translation() - previous_truth.translation()).norm();
      previous_truth = step.true_pose;
      const core::Pose2 dead_reckoned = dead_reckoning.Track(step.odometry.pose);
      if (step.scan) {
        expected.push_back({step.time, {}, step.true_pose, dead_reckoned});
        ++messages;
      }
      ++messages;
      result->duration_s = step.time;
    }
  }

  auto channel = MakeChannel(remote.server);
  SlamClient client(channel);
  std::unique_ptr<PoseRecorder> recorder;
  RSP_RETURN_IF_ERROR(OpenSession(remote, scenario, options, channel, &client, facts, &recorder));
  if (on_ready) on_ready(facts->session_id);

  // Wait for the whole run, as long as it makes progress.
  uint64_t last = 0;
  auto last_progress = std::chrono::steady_clock::now();
  for (;;) {
    const uint64_t applied = recorder->applied();
    if (applied >= messages) break;
    if (applied != last) {
      last = applied;
      last_progress = std::chrono::steady_clock::now();
    } else if (std::chrono::steady_clock::now() - last_progress >
               std::chrono::duration<double>(timeout_s)) {
      return {core::StatusCode::kUnavailable,
              "session '" + facts->session_id + "' applied " + std::to_string(applied) + " of " +
                  std::to_string(messages) + " messages, then nothing for " +
                  std::to_string(timeout_s) + " s"};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  RSP_RETURN_IF_ERROR(Finish(remote, scenario, client, facts->session_id, recorder.get(), expected,
                             1e-3, result, facts));
  result->wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return core::Status::Ok();
}

}  // namespace rsp::clients
