#include "server/session/session.h"

#include <pthread.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <type_traits>

namespace rsp::server {
namespace {

constexpr size_t kMaxBatch = 256;  // Inputs taken from the queue under one lock.
// A worker idle this long sends thinned watchers the pose they have not seen.
constexpr std::chrono::milliseconds kIdlePoseFlush{200};
// A team's worker holding inputs for a stream that may have gone quiet looks again this often.
constexpr std::chrono::milliseconds kCollateRetry{50};
// A turn on the worker pool hands the worker back after the input that passes this (one robot's
// session; a team's takes what its collation releases).
constexpr std::chrono::milliseconds kTurnBudget{2};

// The robot time an input carries; NaN for one rejected before it was decoded.
double InputTime(const SensorInput& input) {
  if (input.unrecorded || !input.rejected.ok()) return std::numeric_limits<double>::quiet_NaN();
  return std::visit([](const auto& payload) { return payload.time; }, input.payload);
}

}  // namespace

size_t Session::EstimateMemoryBytes(const core::PipelineOptions& options,
                                    const SessionLimits& limits, const core::StartingMap* map,
                                    const core::TeamSetup* team) {
  // A localization session's fixed map: catalog entry, grid and id maps, and the
  // relocalizer's index of landmark pairs (some fifty per landmark on an outdoor map).
  const size_t saved_map =
      map && map->mode == core::MapMode::kLocalization ? map->landmarks.size() * 1536 : 0;
  // A queued scan holds its ranges and intensities as doubles; a kept pose is a TimedPose.
  // (A durable session's queued scan also holds its message as it arrived: 2 floats a beam.)
  const size_t scan =
      (2 * sizeof(double) + 2 * sizeof(float)) * static_cast<size_t>(options.laser.beam_count) +
      256;
  // A team: one shared map, each robot's pipeline (its candidates, association, own map
  // before a merge): counted as a whole pipeline per robot it may grow to, an upper bound.
  const size_t pipelines = team ? std::max<size_t>({1, team->starts.size(),
                                                    static_cast<size_t>(team->options.max_robots)})
                                : 1;
  // A team's collation holds up to two queues' worth of inputs beside the queue.
  const size_t queues = team ? 3 : 1;
  return pipelines * core::EstimatePeakMemoryBytes(options) +
         queues * static_cast<size_t>(limits.input_queue_capacity) * scan +
         limits.max_trajectory_poses * sizeof(TimedPose) + saved_map;
}

core::Status Session::Create(std::string id, const core::ValidPipelineOptions& options,
                             const core::PoseEstimate& initial, const SessionLimits& limits,
                             std::shared_ptr<Session>* session, SessionJournal journal,
                             StartingMapPtr map, std::string owner,
                             std::shared_ptr<const core::TeamSetup> team) {
  std::unique_ptr<core::SlamPipeline> pipeline;
  std::unique_ptr<core::TeamPipeline> team_pipeline;
  if (team) {
    if (map) return core::Status::InvalidArgument("a team session maps: it starts from no map");
    RSP_RETURN_IF_ERROR(
        core::TeamPipeline::Create(*options, team->starts, &team_pipeline, team->options));
  } else {
    RSP_RETURN_IF_ERROR(
        core::SlamPipeline::Create(options, initial, &pipeline, map ? *map : core::StartingMap{}));
  }
  std::shared_ptr<Session> created(
      new Session(std::move(id), std::move(pipeline), std::move(team_pipeline), initial, limits));
  created->team_setup_ = std::move(team);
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
      new Session(std::move(id), std::move(pipeline), nullptr, initial, limits));
  session->Start();
  return session;
}

Session::Session(std::string id, std::unique_ptr<core::SlamPipeline> pipeline,
                 std::unique_ptr<core::TeamPipeline> team, const core::PoseEstimate& initial,
                 const SessionLimits& limits)
    : id_(std::move(id)),
      options_(pipeline ? pipeline->options() : team->options()),
      initial_(initial),
      limits_(limits),
      pool_(limits.workers ? limits.workers : WorkerPool::Default()),
      pipeline_(std::move(pipeline)),
      team_(std::move(team)) {
  if (team_) {
    collator_ = std::make_unique<TimeCollator<QueuedInput>>(
        team_->robot_count(), limits.team_wait, static_cast<size_t>(limits.input_queue_capacity),
        TimeCollator<QueuedInput>::Clock::now());
    team_robots_ = team_->robot_count();
  }
  summary_.pose = lead().pose();
  summary_.robot_time = lead().time();
  for (int r = 0; team_ && r < team_->robot_count(); ++r) summary_.robots.push_back(TeamRobot(r));
  newest_poses_.assign(std::max<size_t>(1, summary_.robots.size()), std::nullopt);
  // A saved map's landmarks are there before the first input: published at once.
  SessionUpdate initial_map;
  CollectLandmarkChanges(&initial_map);
  std::lock_guard<std::mutex> lock(state_mutex_);
  ApplyToPublishedMap(initial_map);
}

void Session::Start() {
  started_ = true;
  pool_->Schedule(this);
}

Session::~Session() { Close(); }

EnqueueResult Session::Enqueue(std::vector<SensorInput>* inputs,
                               std::shared_ptr<OutcomeSink> sink) {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (closing_) return EnqueueResult::kClosed;
    const int robots = team_robots_.load();
    const int n = static_cast<int>(inputs->size());
    // All of a message's inputs or none; into an empty queue (or share) whatever its size, so a
    // batch larger than the capacity still goes.
    const int queued = static_cast<int>(queue_.size());
    const auto full = [&](int held, int capacity) { return held > 0 && held + n > capacity; };
    if (full(queued, limits_.input_queue_capacity)) {
      space_waiters_.push_back(sink);
      return EnqueueResult::kFull;
    }
    if (robots > 1) {
      std::map<int, int> adding;
      for (const SensorInput& input : *inputs) ++adding[input.robot_id];
      for (const auto& [robot, count] : adding) {
        const int held = queued_by_robot_[robot];
        if (held > 0 && held + count > limits_.input_queue_capacity / robots) {
          space_waiters_.push_back(sink);
          return EnqueueResult::kFull;
        }
      }
      for (const auto& [robot, count] : adding) queued_by_robot_[robot] += count;
    }
    for (SensorInput& input : *inputs) queue_.push_back({std::move(input), sink});
    inputs->clear();
  }
  pool_->Schedule(this);
  return EnqueueResult::kQueued;
}

EnqueueResult Session::Enqueue(SensorInput&& input, std::shared_ptr<OutcomeSink> sink) {
  std::vector<SensorInput> inputs;
  inputs.push_back(std::move(input));
  const EnqueueResult result = Enqueue(&inputs, std::move(sink));
  if (result != EnqueueResult::kQueued) input = std::move(inputs.front());  // Still the caller's.
  return result;
}

core::Status Session::OpenStream(const std::string& stream_id, const std::string& principal,
                                 int max_open) {
  if (stream_id.size() > kMaxStreamIdBytes) {
    return core::Status::InvalidArgument("stream_id must be at most " +
                                         std::to_string(kMaxStreamIdBytes) + " bytes, got " +
                                         std::to_string(stream_id.size()));
  }
  // Where a stream resumes must be durable: no opening while the journal holds what it could
  // not write.
  if (const core::Status failed = StorageFailure(); !failed.ok()) {
    return {failed.code(), "session '" + id_ + "' takes no input now: " + failed.message()};
  }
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
  return sequences_.Last(stream_id);
}

bool Session::QueueHoldsAny(const std::vector<int>& robots) const {
  return std::any_of(queue_.begin(), queue_.end(), [&](const QueuedInput& queued) {
    return std::find(robots.begin(), robots.end(), queued.input.robot_id) != robots.end();
  });
}

void Session::TakeFromQueue(const std::vector<int>& robots, std::vector<QueuedInput>* batch) {
  // Each stream's order is kept: past an item left behind, its stream gives nothing more.
  std::deque<QueuedInput> rest;
  std::vector<std::string> passed;
  for (QueuedInput& queued : queue_) {
    const std::string& stream = queued.input.stream_id;
    const bool wanted =
        std::find(robots.begin(), robots.end(), queued.input.robot_id) != robots.end();
    if (wanted && batch->size() < kMaxBatch &&
        std::find(passed.begin(), passed.end(), stream) == passed.end()) {
      batch->push_back(std::move(queued));
      continue;
    }
    if (std::find(passed.begin(), passed.end(), stream) == passed.end()) passed.push_back(stream);
    rest.push_back(std::move(queued));
  }
  queue_ = std::move(rest);
}

WorkerPool::Turn Session::WhenIdle(bool holding) {
  const auto now = std::chrono::steady_clock::now();
  if (holding) {
    // A held stream's partner may have gone quiet: collate again then.
    if (now < collate_at_) return {WorkerPool::Turn::Kind::kAt, collate_at_};
    return {WorkerPool::Turn::Kind::kMore, {}};
  }
  // A moment after input: watchers whose pose-rate thinning skipped the latest pose get it, so
  // that none stays on a stale pose when the input pauses or ends; while the journal cannot
  // write it is tried again, so writes resume without new input. Then the session waits for
  // input (or a failed commit): an idle one costs no wake-up.
  if (!idle_work_due_) return {WorkerPool::Turn::Kind::kIdle, {}};
  if (now < idle_at_) return {WorkerPool::Turn::Kind::kAt, idle_at_};
  SendSkippedPoses();
  idle_work_due_ = !RetryStorage();
  if (!idle_work_due_) return {WorkerPool::Turn::Kind::kIdle, {}};
  idle_at_ = now + kIdlePoseFlush;
  return {WorkerPool::Turn::Kind::kAt, idle_at_};
}

WorkerPool::Turn Session::RunTurn() {
  std::vector<QueuedInput> batch;
  std::vector<InputOutcome> outcomes;
  std::vector<std::weak_ptr<OutcomeSink>> waiters;
  bool stop = false;
  // A full collation takes from the queue only the robots it waits for.
  std::vector<int> awaited;
  if (collator_ && collator_->full()) {
    awaited = collator_->Awaited(TimeCollator<QueuedInput>::Clock::now());
  }
  const bool holding = collator_ && collator_->held() > 0;
  bool ready = false;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (storage_wake_) {  // A commit failed: retry the journal in a moment.
      storage_wake_ = false;
      idle_work_due_ = true;
      idle_at_ = std::chrono::steady_clock::now() + kIdlePoseFlush;
    }
    ready = closing_ || (awaited.empty() ? !queue_.empty() : QueueHoldsAny(awaited));
  }
  if (!ready) {  // Without the queue's lock: the idle work publishes (state_mutex_, watchers).
    const WorkerPool::Turn idle = WhenIdle(holding);
    if (idle.kind != WorkerPool::Turn::Kind::kMore) return idle;
  }
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stop = closing_;
    // Closing takes the whole queue at once: it is abandoned below, not applied.
    if (stop || awaited.empty()) {
      const size_t n = stop ? queue_.size() : std::min(queue_.size(), kMaxBatch);
      for (size_t k = 0; k < n; ++k) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
    } else {
      TakeFromQueue(awaited, &batch);
    }
    for (const QueuedInput& taken : batch) {
      const auto queued = queued_by_robot_.find(static_cast<int>(taken.input.robot_id));
      if (queued != queued_by_robot_.end() && --queued->second == 0) {
        queued_by_robot_.erase(queued);
      }
    }
    waiters.swap(space_waiters_);
  }
  for (const auto& waiter : waiters) {
    if (auto sink = waiter.lock()) sink->OnQueueSpace();
  }
  RetryStorage();
  if (collator_) {
    // A team's streams into robot-time order: what may still wait for an earlier input
    // stays held (closing releases it all, to be abandoned below).
    const auto now = TimeCollator<QueuedInput>::Clock::now();
    for (auto& queued : batch) {
      const std::string stream = queued.input.stream_id;
      const int robot = queued.input.robot_id;
      const bool ended = std::holds_alternative<core::EndOfInput>(queued.input.payload);
      collator_->Push(stream, robot, InputTime(queued.input), std::move(queued), now);
      if (ended) collator_->Finish(robot);
    }
    batch.clear();
    while (auto next = collator_->Pop(now, /*drain=*/stop)) batch.push_back(std::move(*next));
    collate_at_ = std::chrono::steady_clock::now() + kCollateRetry;
  }
  const auto handling = std::chrono::steady_clock::now();
  size_t handled = 0;
  deferring_wakes_ = true;
  for (; handled < batch.size(); ++handled) {
    // A turn's budget (one robot's alone): a session with a slow filter gives the worker
    // back after the step that passes it, the rest of its queue waiting for its next turn.
    if (!collator_ && !stop && handled > 0 &&
        std::chrono::steady_clock::now() - handling > kTurnBudget) {
      break;
    }
    // Closing (DeleteSession, a stopping server) stops after the input being applied: what
    // is still queued is not acknowledged, and its clients resend it.
    outcomes.push_back(close_requested_ ? Abandoned(batch[handled].input)
                                        : Handle(batch[handled].input, /*journal=*/true));
  }
  deferring_wakes_ = false;
  for (const auto& watcher : deferred_wakes_) watcher->Wake();  // A second wake-up is a no-op.
  deferred_wakes_.clear();
  if (handled < batch.size()) {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    for (size_t k = batch.size(); k-- > handled;) queue_.push_front(std::move(batch[k]));
    batch.resize(handled);
  }
  if (!batch.empty()) {
    idle_work_due_ = true;
    idle_at_ = std::chrono::steady_clock::now() + kIdlePoseFlush;
  }
  if (collator_) collator_->Credit(std::chrono::steady_clock::now() - handling);
  std::vector<std::shared_ptr<OutcomeSink>> sinks;
  sinks.reserve(batch.size());
  for (auto& queued : batch) sinks.push_back(std::move(queued.sink));
  if (journal_ && !batch.empty()) {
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
  } else if (!batch.empty()) {
    DeliverCommitted(std::move(sinks), std::move(outcomes), core::Status::Ok());
  }
  if (journal_ && journal_->SnapshotDue(/*closing=*/stop)) TakeSnapshot();
  if (stop) {
    std::unique_lock<std::mutex> lock(commit_mutex_);
    commits_done_.wait(lock, [&] { return commits_in_flight_ == 0; });
    lock.unlock();
    Publish(/*final=*/true);
    return {WorkerPool::Turn::Kind::kDone, {}};
  }
  bool more = false;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    more = closing_ || !queue_.empty() || storage_wake_;
  }
  if (more) return {WorkerPool::Turn::Kind::kMore, {}};
  const WorkerPool::Turn idle = WhenIdle(collator_ && collator_->held() > 0);
  return idle;
}

void Session::DeliverCommitted(std::vector<std::shared_ptr<OutcomeSink>> sinks,
                               std::vector<InputOutcome> outcomes, const core::Status& committed) {
  if (!committed.ok()) {
    {
      std::lock_guard<std::mutex> lock(state_mutex_);
      commit_failure_ = committed;
    }
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      storage_wake_ = true;  // An idle worker retries the journal (RetryStorage) from now on.
    }
    pool_->Schedule(this);
  }
  // Each run of one sink's outcomes goes in one call: a batch's inputs get one ack.
  std::vector<InputOutcome> run;
  for (size_t k = 0; k < sinks.size(); ++k) {
    InputOutcome& outcome = outcomes[k];
    if (!committed.ok()) {  // An ack must never cover a record that is not on disk.
      outcome.status = {committed.code(), "session '" + id_ + "': " + committed.message()};
      outcome.unacknowledged = true;
    }
    run.push_back(std::move(outcome));
    if (k + 1 < sinks.size() && sinks[k + 1] == sinks[k]) continue;
    if (sinks[k]) sinks[k]->OnOutcomes(run);
    run.clear();
  }
}

core::Status Session::StorageFailure() const {
  if (!journal_) return core::Status::Ok();
  if (core::Status failed = journal_->failure(); !failed.ok()) return failed;
  std::lock_guard<std::mutex> lock(state_mutex_);
  return commit_failure_;
}

bool Session::RetryStorage() {
  if (StorageFailure().ok()) return true;
  const core::Status retried = journal_->Retry();
  if (!retried.ok()) return false;
  std::lock_guard<std::mutex> lock(state_mutex_);
  commit_failure_ = core::Status::Ok();
  spdlog::info("session '{}' takes input again: its journal is written", id_);
  return true;
}

InputOutcome Session::Handle(const SensorInput& input, bool journal) {
  InputOutcome outcome;
  outcome.sequence = input.sequence;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    if (input.unrecorded) {
      ++rejected_;
      outcome.status = input.rejected;
      return outcome;
    }
    const StreamSequences::Verdict verdict =
        sequences_.Check(input.stream_id, input.sequence, input.digest);
    if (const core::Status refused = SequenceRefusal(input, verdict); !refused.ok()) {
      // Neither journaled nor applied, and the stream's sequence stays where it was.
      ++rejected_;
      outcome.status = refused;
      return outcome;
    }
    if (verdict.place == StreamSequences::Place::kResend) {
      ++duplicates_;
      outcome.duplicate = true;
      return outcome;
    }
    outcome.skipped_first = verdict.skipped_first;
    outcome.skipped_last = verdict.skipped_last;
  }
  if (journal && journal_) {
    // Not journaled, not applied: the state stays what a replay of the journal gives.
    if (const core::Status failed = StorageFailure(); !failed.ok()) {
      outcome.status = failed;
    } else {
      outcome.status = journal_->Append(input);
    }
    if (!outcome.status.ok()) {
      outcome.status = {outcome.status.code(),
                        "session '" + id_ + "': " + outcome.status.message()};
      outcome.unacknowledged = true;
      outcome.skipped_first = outcome.skipped_last = 0;  // Its stream stays where it was.
      return outcome;
    }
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
  sequences_.Record(input.stream_id, input.sequence, input.digest);
  if (status.ok()) {
    ++applied_;
  } else {
    ++rejected_;
  }
  return status;
}

core::Status Session::SequenceRefusal(const SensorInput& input,
                                      const StreamSequences::Verdict& verdict) const {
  const std::string where = fmt::format("stream '{}' (last {})", input.stream_id, verdict.last);
  switch (verdict.place) {
    case StreamSequences::Place::kNext:
      if (input.sequence - verdict.last <= limits_.max_sequence_gap) return core::Status::Ok();
      return {core::StatusCode::kOutOfRange,
              fmt::format("sequence {} jumps {} ahead of {}; the server allows {} "
                          "(--max-sequence-gap)",
                          input.sequence, input.sequence - verdict.last, where,
                          limits_.max_sequence_gap)};
    case StreamSequences::Place::kResend:
      return core::Status::Ok();
    case StreamSequences::Place::kReused:
      return {core::StatusCode::kAlreadyExists,
              fmt::format("sequence {} of {} was already handled with other bytes: not a "
                          "re-send, not applied (a stream's sequence numbers each name one "
                          "message)",
                          input.sequence, where)};
    case StreamSequences::Place::kUnknown:
      break;
  }
  return {core::StatusCode::kFailedPrecondition,
          fmt::format("sequence {} of {} was jumped over, or is older than the {} most recent "
                      "messages the server compares a re-send with: not applied (a stream "
                      "resumes after the sequence its first ack gives)",
                      input.sequence, where, StreamSequences::kRecentDigests)};
}

core::Status Session::Dispatch(const SensorInput& input) {
  if (const auto* join = std::get_if<TeamJoin>(&input.payload)) return Join(input.robot_id, *join);
  if (input.robot_id < 0 || input.robot_id >= robot_count()) {
    return core::Status::InvalidArgument(
        "robot_id " + std::to_string(input.robot_id) + ": this session estimates " +
        std::to_string(robot_count()) + " robot(s), ids from 0" +
        (team_ ? "" : " (a session of several robots is created with CreateSessionRequest.team)"));
  }
  input_robot_ = input.robot_id;
  if (team_) return DispatchTeam(input);
  const double time_before = pipeline_->time();
  const int64_t gaps_before = pipeline_->counts().time_gaps;
  const int64_t merges_before = pipeline_->maintenance_counts().merged;
  const int64_t refusals_before = pipeline_->maintenance_counts().merges_refused;
  const core::RevisitCounts* revisits = pipeline_->revisit_counts();
  const int64_t revisits_before = revisits ? revisits->recognised : 0;
  const core::Status status = std::visit(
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
        } else if constexpr (std::is_same_v<T, RobotSightings>) {
          return core::Status::InvalidArgument(
              "robot sightings need a session of several robots (CreateSessionRequest.team)");
        } else if constexpr (std::is_same_v<T, TeamJoin>) {
          return core::Status::Ok();  // Join's.
        } else {
          pipeline_->Finish();
          return core::Status::Ok();
        }
      },
      input.payload);
  if (pipeline_->counts().time_gaps > gaps_before) {
    spdlog::warn(
        "session '{}': robot time jumped from {:.3f} s to {:.3f} s, confirmed by {} "
        "inputs: taken as a gap (the inputs before the confirmation were rejected)",
        id_, time_before, pipeline_->time(), options_.time_jump_confirmations);
  }
  if (revisits && revisits->recognised > revisits_before) {
    spdlog::info("session '{}': {}", id_, pipeline_->last_revisit());
  }
  if (const auto& maintenance = pipeline_->maintenance_counts();
      maintenance.merged > merges_before) {
    spdlog::info(
        "session '{}': {} suspected double(s) merged at robot time {:.3f} s ({} so far; the "
        "largest pose correction by one merge {:.3f} m)",
        id_, maintenance.merged - merges_before, pipeline_->time(), maintenance.merged,
        maintenance.largest_merge_correction_m);
  }
  if (pipeline_->maintenance_counts().merges_refused > refusals_before) {
    spdlog::info("session '{}': a merge of suspected doubles refused at robot time {:.3f} s: {}",
                 id_, pipeline_->time(), pipeline_->last_merge_refusal());
  }
  return status;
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

TrajectoryPage Session::Trajectory(uint64_t from, size_t max_poses, std::optional<int> robot,
                                   size_t max_scanned) const {
  TrajectoryPage page;
  std::lock_guard<std::mutex> lock(state_mutex_);
  page.oldest_index = trajectory_forgotten_;
  page.total = trajectory_forgotten_ + trajectory_.size();
  page.first_index = std::min(std::max(from, page.oldest_index), page.total);
  auto it = trajectory_.begin() + static_cast<ptrdiff_t>(page.first_index - page.oldest_index);
  if (!robot) {
    const auto count = std::min<size_t>(max_poses, static_cast<size_t>(trajectory_.end() - it));
    page.poses.assign(it, it + static_cast<ptrdiff_t>(count));
    page.next_index = page.first_index + count;
    return page;
  }
  size_t scanned = 0;
  for (; it != trajectory_.end() && page.poses.size() < max_poses && scanned < max_scanned;
       ++it, ++scanned) {
    if (it->robot_id == *robot) page.poses.push_back(*it);
  }
  page.next_index = page.first_index + scanned;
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
  stats.pose_particles = pose_particle_count_;
  stats.relocalization = relocalization_;
  stats.consistency = consistency_;
  stats.calibration = calibration_;
  stats.revisits = revisit_counts_;
  stats.applied_messages = applied_;
  stats.rejected_messages = rejected_;
  stats.duplicate_messages = duplicates_;
  stats.skipped_sequences = sequences_.skipped();
  stats.queue_capacity = limits_.input_queue_capacity;
  stats.watchers = static_cast<int>(watchers_.size());
  stats.conflated_updates = retired_conflated_;
  for (const auto& watcher : watchers_) stats.conflated_updates += watcher.queue->conflated();
  stats.landmarks = summary_.confirmed_landmarks;
  stats.skipped_updates = skipped_updates_;
  stats.trajectory_revisions = trajectory_revisions_;
  stats.worker_odometry = worker_odometry_;
  stats.worker_scan = worker_scan_;
  stats.team = team_stats_;
  // A team before its first input has its robots already (a joining bridge counts them).
  if (team_setup_ && !stats.team) stats.team.emplace();
  if (stats.team) stats.team->robots = summary_.robots;
  if (!commit_failure_.ok()) stats.storage_failure = commit_failure_.message();
  if (journal_) {
    if (const core::Status failed = journal_->failure(); !failed.ok()) {
      stats.storage_failure = failed.message();
    }
  }
  return stats;
}

InputOutcome Session::Abandoned(const SensorInput& input) const {
  InputOutcome outcome;
  outcome.sequence = input.sequence;
  outcome.unacknowledged = true;
  outcome.status = {core::StatusCode::kUnavailable,
                    "session '" + id_ +
                        "' closed before applying this input (deleted, or the server is "
                        "stopping): not acknowledged"};
  return outcome;
}

void Session::Close() {
  std::lock_guard<std::mutex> close_lock(close_mutex_);
  close_requested_ = true;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    closing_ = true;
  }
  if (!started_) return;
  pool_->Schedule(this);
  pool_->WaitDone(this);
}

bool Session::CopyPipelineStats() {
  if (team_) {
    const core::HealthState before = consistency_.state;
    CopyTeamStats();
    return consistency_.state != before;
  }
  stage_times_ = pipeline_->stage_times();
  counts_ = pipeline_->counts();
  maintenance_counts_ = pipeline_->maintenance_counts();
  effective_sample_size_ = pipeline_->effective_sample_size();
  pose_particle_count_ = pipeline_->pose_particle_count();
  skipped_updates_ = pipeline_->skipped_updates();
  calibration_ = pipeline_->calibration();
  if (const core::RevisitCounts* revisits = pipeline_->revisit_counts())
    revisit_counts_ = *revisits;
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

}  // namespace rsp::server
