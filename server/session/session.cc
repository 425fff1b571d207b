#include "server/session/session.h"

#include <pthread.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <type_traits>

namespace rsp::server {
namespace {

constexpr size_t kMaxBatch = 256;  // Inputs taken from the queue under one lock.
// A worker idle this long sends thinned watchers the pose they have not seen.
constexpr std::chrono::milliseconds kIdlePoseFlush{200};

bool SameLandmark(const core::LandmarkEstimate& a, const core::LandmarkEstimate& b) {
  return a.position == b.position && a.covariance == b.covariance && a.status == b.status &&
         a.sightings == b.sightings;
}

}  // namespace

size_t Session::EstimateMemoryBytes(const core::PipelineOptions& options,
                                    const SessionLimits& limits, const core::StartingMap* map) {
  // A localization session's fixed map: catalog entry, grid and id maps, and the
  // relocalizer's index of landmark pairs (some fifty per landmark on an outdoor map).
  const size_t saved_map =
      map && map->mode == core::MapMode::kLocalization ? map->landmarks.size() * 1536 : 0;
  // A queued scan holds its ranges and intensities as doubles; a kept pose is a TimedPose.
  // (A durable session's queued scan also holds its message as it arrived: 2 floats a beam.)
  const size_t scan =
      (2 * sizeof(double) + 2 * sizeof(float)) * static_cast<size_t>(options.laser.beam_count) +
      256;
  return core::EstimatePeakMemoryBytes(options) +
         static_cast<size_t>(limits.input_queue_capacity) * scan +
         limits.max_trajectory_poses * sizeof(TimedPose) + saved_map;
}

core::Status Session::Create(std::string id, const core::PipelineOptions& options,
                             const core::PoseEstimate& initial, const SessionLimits& limits,
                             std::shared_ptr<Session>* session, SessionJournal journal,
                             StartingMapPtr map, std::string owner) {
  std::unique_ptr<core::SlamPipeline> pipeline;
  RSP_RETURN_IF_ERROR(
      core::SlamPipeline::Create(options, initial, &pipeline, map ? *map : core::StartingMap{}));
  std::shared_ptr<Session> created(
      new Session(std::move(id), std::move(pipeline), initial, limits));
  created->map_ = std::move(map);
  created->owner_ = std::move(owner);
  if (journal.replay) {
    // Before the worker starts: nothing else touches the pipeline yet.
    RSP_RETURN_IF_ERROR(journal.replay(
        [&](const std::string& state) { return created->LoadState(state); },
        [&](const SensorInput& input) { created->Handle(input, /*journal=*/false); }));
  }
  created->journal_ = std::move(journal.journal);
  created->Start();
  *session = std::move(created);
  return core::Status::Ok();
}

std::shared_ptr<Session> Session::Create(std::string id,
                                         std::unique_ptr<core::SlamPipeline> pipeline,
                                         const core::PoseEstimate& initial,
                                         const SessionLimits& limits) {
  std::shared_ptr<Session> session(
      new Session(std::move(id), std::move(pipeline), initial, limits));
  session->Start();
  return session;
}

Session::Session(std::string id, std::unique_ptr<core::SlamPipeline> pipeline,
                 const core::PoseEstimate& initial, const SessionLimits& limits)
    : id_(std::move(id)),
      options_(pipeline->options()),
      initial_(initial),
      limits_(limits),
      pipeline_(std::move(pipeline)) {
  summary_.pose = pipeline_->pose();
  summary_.robot_time = pipeline_->time();
  // A saved map's landmarks are there before the first input: published at once.
  SessionUpdate initial_map;
  CollectLandmarkChanges(&initial_map);
  std::lock_guard<std::mutex> lock(state_mutex_);
  ApplyToPublishedMap(initial_map);
}

void Session::Start() {
  worker_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "rsp-session");  // Not the creating gRPC thread's name.
    Run();
  });
}

Session::~Session() { Close(); }

EnqueueResult Session::Enqueue(SensorInput&& input, std::shared_ptr<OutcomeSink> sink) {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (closing_) return EnqueueResult::kClosed;
    if (static_cast<int>(queue_.size()) >= limits_.input_queue_capacity) {
      space_waiters_.push_back(sink);
      return EnqueueResult::kFull;
    }
    queue_.push_back({std::move(input), std::move(sink)});
  }
  queue_changed_.notify_one();
  return EnqueueResult::kQueued;
}

core::Status Session::OpenStream(const std::string& stream_id, const std::string& principal,
                                 int max_open) {
  std::lock_guard<std::mutex> lock(state_mutex_);
  if (max_open > 0 && open_streams_ >= max_open) {
    return core::Status::ResourceExhausted("session '" + id_ + "' has its maximum of " +
                                           std::to_string(max_open) +
                                           " open streams (--max-streams-per-session)");
  }
  const auto [opener, first] = stream_openers_.try_emplace(stream_id, principal);
  if (!first && opener->second != principal) {
    return {core::StatusCode::kPermissionDenied,
            "stream '" + stream_id + "' of session '" + id_ + "' belongs to another principal"};
  }
  ++open_streams_;
  return core::Status::Ok();
}

void Session::CloseStream() {
  std::lock_guard<std::mutex> lock(state_mutex_);
  --open_streams_;
}

uint64_t Session::LastSequence(const std::string& stream_id) const {
  std::lock_guard<std::mutex> lock(state_mutex_);
  const auto it = last_sequence_.find(stream_id);
  return it == last_sequence_.end() ? 0 : it->second;
}

void Session::Run() {
  std::vector<QueuedInput> batch;
  std::vector<InputOutcome> outcomes;
  for (;;) {
    std::vector<std::weak_ptr<OutcomeSink>> waiters;
    bool stop = false;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      // Idle a moment: watchers whose pose-rate thinning skipped the latest pose get it now,
      // so that none stays on a stale pose when the input pauses or ends.
      while (!queue_changed_.wait_for(lock, kIdlePoseFlush,
                                      [&] { return closing_ || !queue_.empty(); })) {
        lock.unlock();
        SendSkippedPoses();
        lock.lock();
      }
      const size_t n = std::min(queue_.size(), kMaxBatch);
      for (size_t k = 0; k < n; ++k) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      waiters.swap(space_waiters_);
      stop = closing_ && queue_.empty();
    }
    for (const auto& waiter : waiters) {
      if (auto sink = waiter.lock()) sink->OnQueueSpace();
    }
    for (auto& queued : batch) outcomes.push_back(Handle(queued.input, /*journal=*/true));
    std::vector<std::shared_ptr<OutcomeSink>> sinks;
    sinks.reserve(batch.size());
    for (auto& queued : batch) sinks.push_back(std::move(queued.sink));
    if (journal_) {
      // Acknowledged means stored: the outcomes wait for the journal's commit, the worker
      // does not (the estimate is published already; a group commit answers later).
      {
        std::lock_guard<std::mutex> lock(commit_mutex_);
        ++commits_in_flight_;
      }
      journal_->Commit([this, sinks = std::move(sinks),
                        outcomes = std::move(outcomes)](const core::Status& committed) mutable {
        DeliverCommitted(std::move(sinks), std::move(outcomes), committed);
        std::lock_guard<std::mutex> lock(commit_mutex_);
        --commits_in_flight_;
        commits_done_.notify_all();
      });
    } else {
      DeliverCommitted(std::move(sinks), std::move(outcomes), core::Status::Ok());
    }
    batch.clear();
    outcomes.clear();
    if (journal_ && journal_->SnapshotDue(/*closing=*/stop)) TakeSnapshot();
    if (stop) break;
  }
  std::unique_lock<std::mutex> lock(commit_mutex_);
  commits_done_.wait(lock, [&] { return commits_in_flight_ == 0; });
  lock.unlock();
  Publish(/*final=*/true);
}

void Session::DeliverCommitted(std::vector<std::shared_ptr<OutcomeSink>> sinks,
                               std::vector<InputOutcome> outcomes, const core::Status& committed) {
  for (size_t k = 0; k < sinks.size(); ++k) {
    InputOutcome& outcome = outcomes[k];
    if (!committed.ok() && outcome.status.ok() && !outcome.duplicate) {
      outcome.status = {
          core::StatusCode::kUnavailable,
          "applied, but the journal could not make it durable: " + committed.message()};
    }
    if (sinks[k]) sinks[k]->OnOutcome(outcome);
  }
}

InputOutcome Session::Handle(const SensorInput& input, bool journal) {
  InputOutcome outcome;
  outcome.sequence = input.sequence;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    const auto it = last_sequence_.find(input.stream_id);
    const uint64_t last = it == last_sequence_.end() ? 0 : it->second;
    if (it != last_sequence_.end() && input.sequence <= last) {
      ++duplicates_;
      outcome.duplicate = true;
      return outcome;
    }
    if (input.sequence - last > limits_.max_sequence_gap) {
      // Neither journaled nor applied, and the stream's sequence stays where it was.
      ++rejected_;
      outcome.status = {core::StatusCode::kOutOfRange,
                        "sequence " + std::to_string(input.sequence) + " jumps " +
                            std::to_string(input.sequence - last) + " ahead of stream '" +
                            input.stream_id + "' (last " + std::to_string(last) +
                            "); the server allows " + std::to_string(limits_.max_sequence_gap) +
                            " (--max-sequence-gap)"};
      return outcome;
    }
  }
  if (journal && journal_) {
    // Not journaled, not applied: the state stays what a replay of the journal gives.
    outcome.status = journal_->Append(input);
    if (!outcome.status.ok()) return outcome;
  }
  const auto start = std::chrono::steady_clock::now();
  outcome.status = Apply(input);
  if (!outcome.status.ok()) return outcome;
  Publish(/*final=*/false);  // Every filter step is published (a slow watcher's queue conflates).
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const bool motion = std::holds_alternative<core::OdometryPose>(input.payload) ||
                      std::holds_alternative<core::ControlInput>(input.payload);
  std::lock_guard<std::mutex> lock(state_mutex_);
  (motion ? worker_odometry_ : worker_scan_).Add(seconds);
  return outcome;
}

core::Status Session::Apply(const SensorInput& input) {
  const core::Status status = input.rejected.ok() ? Dispatch(input) : input.rejected;
  std::lock_guard<std::mutex> lock(state_mutex_);
  last_sequence_[input.stream_id] = input.sequence;
  if (status.ok()) {
    ++applied_;
  } else {
    ++rejected_;
  }
  return status;
}

core::Status Session::Dispatch(const SensorInput& input) {
  if (input.robot_id < 0 || input.robot_id >= pipeline_->robot_count()) {
    return core::Status::InvalidArgument(
        "robot_id " + std::to_string(input.robot_id) + ": this session estimates " +
        std::to_string(pipeline_->robot_count()) + " robot(s), ids from 0");
  }
  return std::visit(
      [&](const auto& payload) {
        using T = std::decay_t<decltype(payload)>;
        if constexpr (std::is_same_v<T, core::OdometryPose>) {
          return pipeline_->AddOdometry(payload);
        } else if constexpr (std::is_same_v<T, core::ControlInput>) {
          return pipeline_->AddControl(payload);
        } else if constexpr (std::is_same_v<T, core::LaserScan>) {
          return pipeline_->AddScan(payload);
        } else if constexpr (std::is_same_v<T, core::ObservationSet>) {
          return pipeline_->AddObservations(payload);
        } else {
          pipeline_->Finish();
          return core::Status::Ok();
        }
      },
      input.payload);
}

void Session::CollectLandmarkChanges(SessionUpdate* update) {
  const core::LandmarkChanges changes = pipeline_->TakeLandmarkChanges();
  if (changes.all) {
    update->landmarks = pipeline_->confirmed_landmarks();
  } else {
    for (const int64_t id : changes.changed) {
      if (auto landmark = pipeline_->landmark(id)) update->landmarks.push_back(*landmark);
    }
  }
  update->removed_landmarks = changes.removed;
  std::unordered_map<int64_t, core::LandmarkEstimate> tentative;
  for (auto& landmark : pipeline_->tentative_landmarks()) {
    const auto it = published_tentative_.find(landmark.id);
    if (it == published_tentative_.end() || !SameLandmark(it->second, landmark)) {
      update->landmarks.push_back(landmark);
    }
    tentative.emplace(landmark.id, std::move(landmark));
  }
  for (const auto& [id, landmark] : published_tentative_) {
    if (!tentative.count(id)) update->removed_landmarks.push_back(id);
  }
  published_tentative_.swap(tentative);
}

void Session::ApplyToPublishedMap(const SessionUpdate& update) {
  for (const auto& landmark : update.landmarks) {
    const auto [it, added] = landmarks_.insert_or_assign(landmark.id, landmark);
    summary_.confirmed_landmarks += added && landmark.status == core::LandmarkStatus::kConfirmed;
  }
  for (const int64_t id : update.removed_landmarks) {
    const auto it = landmarks_.find(id);
    if (it == landmarks_.end()) continue;
    summary_.confirmed_landmarks -= it->second.status == core::LandmarkStatus::kConfirmed;
    landmarks_.erase(it);
  }
}

uint64_t Session::ReviseTrajectory(const core::TrajectoryRevision& revision) {
  // Times never decrease along the trajectory: the first revised pose by binary search.
  const auto first =
      std::lower_bound(trajectory_.begin(), trajectory_.end(), revision.from_time,
                       [](const TimedPose& pose, double time) { return pose.robot_time < time; });
  const uint64_t index = trajectory_forgotten_ + static_cast<uint64_t>(first - trajectory_.begin());
  ++trajectory_revisions_;
  trajectory_.erase(first, trajectory_.end());
  for (const auto& [key, pose] : revision.poses) {
    if (key.time < revision.from_time) continue;
    trajectory_.push_back({key.time, pose, key.robot_id});
  }
  return index;
}

void Session::Publish(bool final) {
  SessionUpdate update;
  update.pose = pipeline_->pose();
  update.robot_time = pipeline_->time();
  update.final = final;
  // Landmarks change only when a correction ran or the past was revised (a smoother's last
  // optimization runs without one); between scans an update is a pose.
  const std::optional<core::TrajectoryRevision> revision = pipeline_->TakeTrajectoryRevision();
  const int64_t corrections = pipeline_->counts().corrections;
  if (corrections != published_corrections_ || revision) {
    published_corrections_ = corrections;
    CollectLandmarkChanges(&update);
  }

  std::vector<std::shared_ptr<UpdateQueue>> wake;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    update.applied_messages = applied_;
    summary_.applied_messages = applied_;  // Published together with the estimate it produced.
    summary_.robot_time = update.robot_time;
    summary_.pose = update.pose;
    ApplyToPublishedMap(update);
    if (revision) update.trajectory_revised_from = ReviseTrajectory(*revision);
    // A step that changed neither time nor pose (a rejected input, say) adds nothing.
    const core::Pose2& pose = update.pose.pose;
    if (trajectory_.empty() || trajectory_.back().robot_time != update.robot_time ||
        trajectory_.back().pose.x != pose.x || trajectory_.back().pose.y != pose.y ||
        trajectory_.back().pose.theta != pose.theta) {
      trajectory_.push_back({update.robot_time, pose, 0});
      if (trajectory_.size() > limits_.max_trajectory_poses) {
        trajectory_.pop_front();
        ++trajectory_forgotten_;
      }
    }
    const int64_t recoveries = consistency_.recoveries;
    if (CopyPipelineStats()) update.consistency = consistency_;
    if (consistency_.recoveries != recoveries) {
      spdlog::info(
          "session {}: a run of rejected sightings: pose covariance inflated (recovery {}, {} "
          "sightings rejected so far)",
          id_, consistency_.recoveries, consistency_.rejected_sightings);
    }
    if (update.consistency) {
      spdlog::info("session {}: estimate {}: {}", id_, core::HealthStateName(consistency_.state),
                   consistency_.reason);
    }
    final_published_ = final_published_ || final;
    const bool pose_only = update.landmarks.empty() && update.removed_landmarks.empty() &&
                           !update.trajectory_revised_from && !update.consistency && !final;
    for (auto& watcher : watchers_) {
      if (pose_only && update.robot_time < watcher.last_robot_time + watcher.min_pose_interval_s) {
        watcher.behind = true;
        continue;
      }
      watcher.last_robot_time = update.robot_time;
      watcher.behind = false;
      if (watcher.queue->Push(update)) wake.push_back(watcher.queue);
    }
  }
  for (const auto& watcher : wake) watcher->Wake();
}

void Session::SendSkippedPoses() {
  std::vector<std::shared_ptr<UpdateQueue>> wake;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    SessionUpdate update{};  // The published pose, alone.
    update.robot_time = summary_.robot_time;
    update.pose = summary_.pose;
    update.applied_messages = summary_.applied_messages;
    for (auto& watcher : watchers_) {
      if (!watcher.behind) continue;
      watcher.behind = false;
      watcher.last_robot_time = update.robot_time;
      if (watcher.queue->Push(update)) wake.push_back(watcher.queue);
    }
  }
  for (const auto& watcher : wake) watcher->Wake();
}

std::shared_ptr<UpdateQueue> Session::AddWatcher(std::function<void()> listener,
                                                 double min_pose_interval_s) {
  auto watcher = std::make_shared<UpdateQueue>(limits_.watcher_queue_capacity);
  watcher->set_listener(std::move(listener));
  std::lock_guard<std::mutex> lock(state_mutex_);
  SessionUpdate snapshot;
  snapshot.snapshot = true;
  snapshot.robot_time = summary_.robot_time;
  snapshot.applied_messages = summary_.applied_messages;
  snapshot.pose = summary_.pose;
  snapshot.landmarks = PublishedLandmarks();
  snapshot.final = final_published_;
  snapshot.consistency = consistency_;
  const double time = snapshot.robot_time;
  watcher->Push(std::move(snapshot));
  watchers_.push_back({watcher, min_pose_interval_s, time, false});
  return watcher;
}

std::vector<core::LandmarkEstimate> Session::PublishedLandmarks() const {
  std::vector<core::LandmarkEstimate> out;
  out.reserve(landmarks_.size());
  // Confirmed (positive ids) first, then tentative (ids -1, -2, ...: oldest first).
  for (auto it = landmarks_.lower_bound(0); it != landmarks_.end(); ++it) {
    out.push_back(it->second);
  }
  for (auto it = std::make_reverse_iterator(landmarks_.lower_bound(0)); it != landmarks_.rend();
       ++it) {
    out.push_back(it->second);
  }
  return out;
}

void Session::RemoveWatcher(const std::shared_ptr<UpdateQueue>& watcher) {
  std::lock_guard<std::mutex> lock(state_mutex_);
  const auto it = std::find_if(watchers_.begin(), watchers_.end(),
                               [&](const Watcher& w) { return w.queue == watcher; });
  if (it == watchers_.end()) return;
  retired_conflated_ += watcher->conflated();
  watchers_.erase(it);
}

SessionSnapshot Session::Snapshot() const {
  SessionSnapshot snapshot;
  std::lock_guard<std::mutex> lock(state_mutex_);
  snapshot.applied_messages = summary_.applied_messages;
  snapshot.estimate.time = summary_.robot_time;
  snapshot.estimate.pose = summary_.pose;
  snapshot.estimate.landmarks = PublishedLandmarks();
  return snapshot;
}

SessionSummary Session::Summary() const {
  std::lock_guard<std::mutex> lock(state_mutex_);
  return summary_;
}

TrajectoryPage Session::Trajectory(uint64_t from, size_t max_poses) const {
  TrajectoryPage page;
  std::lock_guard<std::mutex> lock(state_mutex_);
  page.oldest_index = trajectory_forgotten_;
  page.total = trajectory_forgotten_ + trajectory_.size();
  page.first_index = std::min(std::max(from, page.oldest_index), page.total);
  const auto begin =
      trajectory_.begin() + static_cast<ptrdiff_t>(page.first_index - page.oldest_index);
  const auto count = std::min<size_t>(max_poses, static_cast<size_t>(trajectory_.end() - begin));
  page.poses.assign(begin, begin + static_cast<ptrdiff_t>(count));
  return page;
}

SessionStats Session::Stats() const {
  SessionStats stats;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stats.queue_depth = static_cast<int>(queue_.size());
  }
  std::lock_guard<std::mutex> lock(state_mutex_);
  stats.stage_times = stage_times_;
  stats.counts = counts_;
  stats.maintenance = maintenance_counts_;
  stats.effective_sample_size = effective_sample_size_;
  stats.relocalization = relocalization_;
  stats.consistency = consistency_;
  stats.calibration = calibration_;
  stats.applied_messages = applied_;
  stats.rejected_messages = rejected_;
  stats.duplicate_messages = duplicates_;
  stats.queue_capacity = limits_.input_queue_capacity;
  stats.watchers = static_cast<int>(watchers_.size());
  stats.conflated_updates = retired_conflated_;
  for (const auto& watcher : watchers_) stats.conflated_updates += watcher.queue->conflated();
  stats.landmarks = summary_.confirmed_landmarks;
  stats.skipped_updates = skipped_updates_;
  stats.trajectory_revisions = trajectory_revisions_;
  stats.worker_odometry = worker_odometry_;
  stats.worker_scan = worker_scan_;
  return stats;
}

void Session::Close() {
  std::lock_guard<std::mutex> close_lock(close_mutex_);
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    closing_ = true;
  }
  queue_changed_.notify_one();
  if (worker_.joinable()) worker_.join();
}

void Session::TakeSnapshot() {
  std::string state;
  if (SaveState(&state)) journal_->Snapshot(std::move(state));
}

bool Session::SaveState(std::string* state) const {
  core::StateWriter out;
  out.Put<uint32_t>(2);  // The layout's version (2: calibration and consistency monitor).
  if (!pipeline_->SaveState(&out)) return false;
  out.Put(published_corrections_);
  std::lock_guard<std::mutex> lock(state_mutex_);
  std::vector<std::pair<std::string, uint64_t>> sequences(last_sequence_.begin(),
                                                          last_sequence_.end());
  std::sort(sequences.begin(), sequences.end());
  out.Put<uint64_t>(sequences.size());
  for (const auto& [stream, sequence] : sequences) {
    out.Put(stream);
    out.Put(sequence);
  }
  out.Put(applied_);
  out.Put(rejected_);
  out.Put(duplicates_);
  out.Put(trajectory_forgotten_);
  out.Put<uint64_t>(trajectory_.size());
  for (const TimedPose& pose : trajectory_) {
    out.Put(pose.robot_time);
    out.Put(pose.pose);
    out.Put(pose.robot_id);
  }
  *state = out.Take();
  return true;
}

bool Session::CopyPipelineStats() {
  stage_times_ = pipeline_->stage_times();
  counts_ = pipeline_->counts();
  maintenance_counts_ = pipeline_->maintenance_counts();
  effective_sample_size_ = pipeline_->effective_sample_size();
  skipped_updates_ = pipeline_->skipped_updates();
  calibration_ = pipeline_->calibration();
  const core::ConsistencyReport& consistency = pipeline_->consistency();
  const bool changed = consistency.state != consistency_.state;
  consistency_ = consistency;
  CopyRelocalization();
  return changed;
}

void Session::CopyRelocalization() {
  const core::RelocalizationStatus* status = pipeline_->relocalization();
  if (!status) return;
  if (!relocalization_ || relocalization_->locks != status->locks ||
      relocalization_->lost_locks != status->lost_locks ||
      relocalization_->off_map_searches != status->off_map_searches ||
      relocalization_->searched_scans != status->searched_scans) {
    relocalization_ = *status;  // Its words change only with these counts.
  }
}

core::Status Session::LoadState(const std::string& state) {
  core::StateReader in(state);
  uint32_t version = 0;
  if (!in.Get(&version) || version != 2) {
    return core::Status::InvalidArgument("session snapshot layout version " +
                                         std::to_string(version) +
                                         " is not this server's (2): written by another release");
  }
  // Into a new pipeline: a load that fails half way leaves this session as it was.
  std::unique_ptr<core::SlamPipeline> pipeline;
  RSP_RETURN_IF_ERROR(core::SlamPipeline::Create(options_, initial_, &pipeline,
                                                 map_ ? *map_ : core::StartingMap{}));
  RSP_RETURN_IF_ERROR(pipeline->LoadState(&in));
  int64_t corrections = 0;
  uint64_t streams = 0;
  if (!in.Get(&corrections) || !in.GetCount(&streams, sizeof(uint64_t) * 2)) {
    return in.Error("session streams");
  }
  std::unordered_map<std::string, uint64_t> sequences;
  for (uint64_t k = 0; k < streams; ++k) {
    std::string stream;
    uint64_t sequence = 0;
    if (!in.Get(&stream) || !in.Get(&sequence)) return in.Error("session streams");
    sequences[stream] = sequence;
  }
  uint64_t applied = 0, rejected = 0, duplicates = 0, forgotten = 0, poses = 0;
  if (!in.Get(&applied) || !in.Get(&rejected) || !in.Get(&duplicates) || !in.Get(&forgotten) ||
      !in.GetCount(&poses, 4 * sizeof(double))) {
    return in.Error("session counts");
  }
  std::deque<TimedPose> trajectory;
  for (uint64_t k = 0; k < poses; ++k) {
    TimedPose pose;
    if (!in.Get(&pose.robot_time) || !in.Get(&pose.pose) || !in.Get(&pose.robot_id)) {
      return in.Error("session trajectory");
    }
    trajectory.push_back(pose);
  }
  if (!in.done()) return in.Error("end");

  pipeline_ = std::move(pipeline);
  published_corrections_ = corrections;
  // What was published is the pipeline's map as it stands: every applied input was published.
  published_tentative_.clear();
  std::lock_guard<std::mutex> lock(state_mutex_);
  landmarks_.clear();
  summary_.confirmed_landmarks = 0;
  for (const auto& landmark : pipeline_->confirmed_landmarks()) {
    landmarks_[landmark.id] = landmark;
    ++summary_.confirmed_landmarks;
  }
  for (const auto& landmark : pipeline_->tentative_landmarks()) {
    landmarks_[landmark.id] = landmark;
    published_tentative_[landmark.id] = landmark;
  }
  summary_.pose = pipeline_->pose();
  summary_.robot_time = pipeline_->time();
  summary_.applied_messages = applied;
  last_sequence_ = std::move(sequences);
  applied_ = applied;
  rejected_ = rejected;
  duplicates_ = duplicates;
  trajectory_ = std::move(trajectory);
  trajectory_forgotten_ = forgotten;
  CopyPipelineStats();
  return core::Status::Ok();
}

}  // namespace rsp::server
