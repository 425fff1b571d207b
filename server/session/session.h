#ifndef RSP_SERVER_SESSION_SESSION_H_
#define RSP_SERVER_SESSION_SESSION_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "core/map/starting_map.h"
#include "core/pipeline/slam_pipeline.h"
#include "core/pipeline/team_pipeline.h"
#include "server/session/input_journal.h"
#include "server/session/session_types.h"
#include "server/session/stream_sequences.h"
#include "server/session/time_collator.h"
#include "server/session/update_queue.h"
#include "server/session/worker_pool.h"

namespace rsp::server {

// A stream id's bound: it is copied into every journal record of its stream (300 ids of 1 MB
// once took 619 MiB of memory and a 300 MB journal).
inline constexpr size_t kMaxStreamIdBytes = 128;

struct SessionLimits {
  int input_queue_capacity = 4096;
  int watcher_queue_capacity = 64;
  size_t max_trajectory_poses = 1 << 20;  // Kept for GetTrajectory; older ones are forgotten.
  // An input whose sequence is more than this ahead of its stream's last one is refused
  // (OUT_OF_RANGE), not applied: one forged far-ahead sequence would otherwise turn every
  // later message of the stream into a "duplicate". Clients number their messages 1, 2, ...
  uint64_t max_sequence_gap = 1000;
  // A team's inputs wait this long for a robot that has gone silent (TimeCollator).
  std::chrono::milliseconds team_wait{500};
  // The threads the session runs on (rsp-server --workers); null: WorkerPool::Default().
  std::shared_ptr<WorkerPool> workers = nullptr;
};

// A page of the trajectory: poses [first_index, first_index + poses.size()) of all the poses
// published so far (`total`); indices below `oldest_index` were forgotten.
struct TrajectoryPage {
  std::vector<TimedPose> poses;
  uint64_t first_index = 0;
  uint64_t oldest_index = 0;
  uint64_t total = 0;
  uint64_t next_index = 0;  // After the last pose looked at.
};

// What a unary read (GetMap) sees: the estimate as last published.
struct SessionSnapshot {
  core::SlamEstimate estimate;  // Confirmed landmarks, then tentative, each in id order.
  uint64_t applied_messages = 0;
};

// The published estimate without its map (GetPose, GetSession): O(1) to read.
struct SessionSummary {
  double robot_time = 0.0;
  core::PoseEstimate pose;  // A team's: the robot that moved last,
  int robot_id = 0;         // this one.
  uint64_t applied_messages = 0;
  int confirmed_landmarks = 0;
  std::vector<RobotState> robots;  // A team session's, by robot id; empty otherwise.
};

// A team session's robots, merges and sightings of robots.
struct TeamStats {
  std::vector<RobotState> robots;  // As published (SessionSummary::robots).
  std::vector<core::TeamMerge> merges;
  core::TeamCounts counts;
  std::string last_merge_refusal;
  // Inputs held to be applied in robot-time order across the robots' streams (TimeCollator):
  // now, and released out of their arrival order so far.
  int held_inputs = 0;
  uint64_t reordered_inputs = 0;
};

struct SessionStats {
  core::StageTimes stage_times;
  core::PipelineCounts counts;
  core::MapMaintenanceCounts maintenance;
  uint64_t applied_messages = 0;
  uint64_t rejected_messages = 0;
  uint64_t duplicate_messages = 0;
  uint64_t skipped_sequences = 0;  // Sequence numbers the streams jumped over.
  int queue_depth = 0;
  int queue_capacity = 0;
  int watchers = 0;
  uint64_t conflated_updates = 0;  // Over all watchers, past and present.
  int landmarks = 0;
  std::optional<double> effective_sample_size;               // Particle filters only.
  std::optional<int> pose_particles;                         // In use (particle filters).
  std::optional<core::RelocalizationStatus> relocalization;  // Localization sessions only.
  core::ConsistencyReport consistency;
  std::optional<core::CalibrationEstimate> calibration;  // When the session calibrates.
  core::RevisitCounts revisits;                          // Zero unless revisits.enabled.
  int64_t skipped_updates = 0;
  uint64_t trajectory_revisions = 0;  // Since this process started the session.
  // The worker's time per input (apply and publish), by kind: the session's cost per message.
  core::StageTime worker_odometry;
  core::StageTime worker_scan;
  // Why the session takes no input now (its journal cannot write: a full disk); "" when it does.
  std::string storage_failure;
  std::optional<TeamStats> team;  // A team session only.
};

enum class EnqueueResult { kQueued, kFull, kClosed };

// A durable session's journal, and the inputs it replays before taking new ones (none for a
// new session).
struct SessionJournal {
  std::shared_ptr<InputJournal> journal;
  JournalReplay replay;
};

// One SLAM session: a pipeline, a bounded input queue whose inputs a WorkerPool's threads apply
// a turn at a time (one thread at a time: "the worker"), and the fan-out of updates to its
// watchers. The pipeline is touched only by the worker; callers (gRPC threads) only queue inputs
// and read published snapshots, so no filter work runs on them.
//
// Locks: queue_mutex_ guards the input queue, closing_ and space waiters; state_mutex_ guards
// the published snapshot, the per-stream sequences, the watcher list and the stats. They are
// never held together, and no callback into a sink or a watcher runs while either is held.
// A saved map a session starts from (localization or continuing); null: a mapping session.
using StartingMapPtr = std::shared_ptr<const core::StartingMap>;

class Session : private WorkerPool::Task {
 public:
  // Fails with INVALID_ARGUMENT naming the field when the options are invalid. With a
  // journal, every input is journaled before it is applied, and its outcome goes out once the
  // journal has committed it; `journal.replay` is applied first, as the same steps (so the
  // session reaches the state it had, bit for bit), and its error fails the creation.
  // `map`: the saved map the session starts from. `team`: the session hosts a team of robots
  // (core::TeamPipeline; `initial` is unused), one map; null: one robot.
  static core::Status Create(std::string id, const core::ValidPipelineOptions& options,
                             const core::PoseEstimate& initial, const SessionLimits& limits,
                             std::shared_ptr<Session>* session, SessionJournal journal = {},
                             StartingMapPtr map = nullptr, std::string owner = "",
                             std::shared_ptr<const core::TeamSetup> team = nullptr);
  // The most memory a session with these options and limits can hold: its pipeline's peak,
  // a full input queue of scans, a full trajectory, a saved map's landmarks. What the
  // server's budget reserves.
  static size_t EstimateMemoryBytes(const core::PipelineOptions& options,
                                    const SessionLimits& limits,
                                    const core::StartingMap* map = nullptr,
                                    const core::TeamSetup* team = nullptr);
  // A session over a pipeline built by the caller (custom stages).
  static std::shared_ptr<Session> Create(std::string id,
                                         std::unique_ptr<core::SlamPipeline> pipeline,
                                         const core::PoseEstimate& initial,
                                         const SessionLimits& limits);
  ~Session();  // Close()s.

  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // Queues an input; never blocks. kFull: nothing queued, and sink->OnQueueSpace() follows once
  // there is room. kClosed: the session is closing. Outcomes reach the sink from the worker.
  // `input` is moved from only when it is queued (a held input stays the caller's, uncopied).
  EnqueueResult Enqueue(SensorInput&& input, std::shared_ptr<OutcomeSink> sink);
  // A message's inputs (a batch's), all queued together or none; `inputs` is emptied when they
  // are. Into an empty queue they go whatever their number.
  EnqueueResult Enqueue(std::vector<SensorInput>* inputs, std::shared_ptr<OutcomeSink> sink);
  EnqueueResult Enqueue(const SensorInput& input, std::shared_ptr<OutcomeSink> sink) {
    SensorInput copy = input;
    return Enqueue(std::move(copy), std::move(sink));
  }

  // The last sequence applied (or rejected) for a stream id, 0 if none: where a client resumes.
  uint64_t LastSequence(const std::string& stream_id) const;

  // Admits one more open stream: RESOURCE_EXHAUSTED when `max_open` are open already (0: no
  // limit), PERMISSION_DENIED when `stream_id` was opened first by another principal (a
  // stream id belongs to its first opener while the session is in memory). Each admitted
  // stream is given back with CloseStream().
  core::Status OpenStream(const std::string& stream_id, const std::string& principal, int max_open);
  void CloseStream();

  // Registers a watcher: its queue starts with a snapshot of the current map, then receives
  // every later change, with nothing missed or repeated in between. With a positive
  // min_pose_interval_s, pose-only updates closer than that in robot time are skipped.
  // With every_pose, merged updates keep their poses (SessionUpdate::passed_poses).
  std::shared_ptr<UpdateQueue> AddWatcher(std::function<void()> listener,
                                          double min_pose_interval_s = 0.0,
                                          bool every_pose = false);
  void RemoveWatcher(const std::shared_ptr<UpdateQueue>& watcher);

  SessionSnapshot Snapshot() const;  // Copies the whole map.
  SessionSummary Summary() const;    // No landmark is copied.
  SessionStats Stats() const;

  // Up to max_poses published poses from index `from` (or from the oldest still kept): how an
  // evaluation over a lossy link gets every pose however its watcher was conflated.
  // With `robot`, only that robot's poses, looking at no more than max_scanned of all;
  // TrajectoryPage::next_index is where the next page starts.
  TrajectoryPage Trajectory(uint64_t from, size_t max_poses, std::optional<int> robot = {},
                            size_t max_scanned = SIZE_MAX) const;

  // Stops accepting input, finishes the input being applied (the queued ones are neither
  // applied nor acknowledged: their clients resend them), sends watchers a final update and
  // waits for the session's last turn on its pool: within one input's time, however long the
  // queue. Idempotent. Not from one of the pool's threads.
  void Close();

  // The whole session (pipeline, stream sequences, counts, trajectory) as bytes, and back into
  // a session created with the same options and not started: a durable session's snapshot.
  // false: its pipeline cannot be saved (a custom stage).
  bool SaveState(std::string* state) const;
  core::Status LoadState(const std::string& state);

  const std::string& id() const { return id_; }
  const core::PipelineOptions& options() const { return options_; }
  const core::PoseEstimate& initial() const { return initial_; }
  const core::StartingMap* starting_map() const { return map_.get(); }  // Null: mapping.
  const core::TeamSetup* team() const { return team_setup_.get(); }     // Null: one robot.
  // The principal the session belongs to ("" when it was created without authentication).
  const std::string& owner() const { return owner_; }
  bool durable() const { return journal_ != nullptr; }  // Inputs are journaled (SensorInput::wire).

 private:
  // Exactly one of `pipeline` and `team` is set.
  Session(std::string id, std::unique_ptr<core::SlamPipeline> pipeline,
          std::unique_ptr<core::TeamPipeline> team, const core::PoseEstimate& initial,
          const SessionLimits& limits);

  struct QueuedInput {
    SensorInput input;
    std::shared_ptr<OutcomeSink> sink;
  };
  // Under queue_mutex_: whether the queue holds an input of these robots, and those inputs
  // moved into `batch` (at most kMaxBatch), each stream's order kept.
  bool QueueHoldsAny(const std::vector<int>& robots) const;
  void TakeFromQueue(const std::vector<int>& robots, std::vector<QueuedInput>* batch);
  // A team's inputs across its streams, in robot-time order (worker only).
  std::unique_ptr<TimeCollator<QueuedInput>> collator_;

  void Start();  // Gives the session to its pool.
  // One turn on the pool (worker): inputs from the queue within kTurnBudget, or what a team's
  // collation releases; the last (kDone) once closing, after the final publish.
  WorkerPool::Turn RunTurn() override;
  // With nothing ready: what the session waits for (a collation retry, the idle pose flush and
  // journal retry, or nothing); kMore when a held collation is due again now.
  WorkerPool::Turn WhenIdle(bool holding);
  void TakeSnapshot();  // Worker only: hands the state to the journal.
  // Delivers a batch's outcomes once the journal has committed it (from the journal's thread
  // for a group commit); `committed` turns applied inputs into errors when it failed.
  // Worker: when the journal or a commit failed, tries the journal again; true when it takes
  // input (logged when it comes back).
  bool RetryStorage();
  // Why input is refused now, or OK (any thread; takes state_mutex_).
  core::Status StorageFailure() const;
  void DeliverCommitted(std::vector<std::shared_ptr<OutcomeSink>> sinks,
                        std::vector<InputOutcome> outcomes, const core::Status& committed);
  // One input, as the worker handles it: duplicates skipped, the rest journaled (when
  // `journal`), applied and published.
  InputOutcome Handle(const SensorInput& input, bool journal);
  core::Status Apply(const SensorInput& input);         // Counts it and records its sequence.
  core::Status Dispatch(const SensorInput& input);      // Hands the payload to the pipeline.
  core::Status DispatchTeam(const SensorInput& input);  // Dispatch's, for a team's robot.
  core::Status Join(int robot, const TeamJoin& join);   // Dispatch's, for a joining robot.
  // The published state's per-robot parts (the summary, newest poses, watchers' thinning, the
  // collator) for robots that joined (requires state_mutex_; worker only).
  void MakeRoomForRobots();
  // The pipeline whose counts and health the session reports: a team's robot 0 (worker only).
  const core::SlamPipeline& lead() const { return team_ ? team_->robot(0) : *pipeline_; }
  int robot_count() const { return team_ ? team_->robot_count() : 1; }
  RobotState TeamRobot(int r) const;  // Worker only.
  // A team's counts, times and health over its robots into the published stats (requires
  // state_mutex_); the health is the worst robot's, its reason naming the robot.
  void CopyTeamStats();
  InputOutcome Abandoned(const SensorInput& input) const;  // Closed before it was applied.
  // Why `input` has no place in its stream at `verdict` (OK when it has one). Under
  // state_mutex_.
  core::Status SequenceRefusal(const SensorInput& input,
                               const StreamSequences::Verdict& verdict) const;
  void Publish(bool final);
  void SendSkippedPoses();  // Worker, when idle: see kIdlePoseFlush.
  // Fills `update` with the landmarks changed since the last publish (worker only).
  void CollectLandmarkChanges(SessionUpdate* update);
  // The pipeline's counts, timings, health and calibration into the published stats; true when
  // the health state changed (requires state_mutex_).
  bool CopyPipelineStats();
  // The pipeline's relocalization status into relocalization_ (requires state_mutex_).
  void CopyRelocalization();
  // Applies a revision of past poses to the trajectory; returns the first revised index.
  // Requires state_mutex_.
  uint64_t ReviseTrajectory(const core::TrajectoryRevision& revision);
  void RememberNewestPoses();  // newest_poses_ from the trajectory (requires state_mutex_).
  void ApplyToPublishedMap(const SessionUpdate& update);  // Requires state_mutex_.
  // The published map, confirmed landmarks then tentative (requires state_mutex_).
  // The tentative landmarks to publish: the pipeline's, or a team's merged robots' (ids made
  // distinct across robots).
  std::vector<core::LandmarkEstimate> TentativeLandmarks() const;
  // Adds to `update` the tentative landmarks that changed since the last publish, and removes
  // those gone (promoted or dropped).
  void CollectTentativeChanges(SessionUpdate* update);
  std::vector<core::LandmarkEstimate> PublishedLandmarks() const;

  const std::string id_;
  const core::PipelineOptions options_;
  const core::PoseEstimate initial_;
  StartingMapPtr map_;  // Set before the worker starts, then never changed.
  std::string owner_;   // Likewise.
  const SessionLimits limits_;
  const std::shared_ptr<WorkerPool> pool_;
  std::unique_ptr<core::SlamPipeline> pipeline_;       // Worker thread only; null for a team.
  std::unique_ptr<core::TeamPipeline> team_;           // Worker thread only; null for one robot.
  std::shared_ptr<const core::TeamSetup> team_setup_;  // Set before the worker starts.
  std::vector<TeamJoin> joined_;  // The robots that joined since, in order (worker only).
  int input_robot_ = 0;           // The robot of the input being published (worker only).
  size_t published_merges_ = 0;   // The team's merges already sent to watchers (worker only).
  // Worker thread only (failure() from any); null: not durable.
  std::shared_ptr<InputJournal> journal_;
  // The tentative landmarks as last published (worker only): they are few, so each
  // correction compares them all; confirmed ones come from the filter's change set.
  std::unordered_map<int64_t, core::LandmarkEstimate> published_tentative_;
  int64_t published_corrections_ = -1;  // Worker only.

  mutable std::mutex queue_mutex_;
  std::deque<QueuedInput> queue_;
  // A team's robots share the queue: each may hold capacity / robots of it, so the robot a
  // full collation waits for always has room, and the worker takes it past the others
  // (TakeFromQueue). Without both, a slow worker's collation released the robots ahead past a
  // lagging one (MRCLAM D1, five smoother robots: 3,515 of 6,453 sightings out of time).
  std::map<int, int> queued_by_robot_;  // Its robots' queued counts.
  std::atomic<int> team_robots_{0};     // 0: not a team.
  std::vector<std::weak_ptr<OutcomeSink>> space_waiters_;
  bool closing_ = false;
  bool storage_wake_ = false;  // A commit failed: the idle worker retries the journal.
  std::atomic<bool> close_requested_{false};  // closing_, read by the worker between inputs.

  mutable std::mutex state_mutex_;
  SessionSummary summary_;
  // The published map by id (tentative ids are negative, confirmed positive), updated by each
  // step's delta: O(changes log N) per step.
  std::map<int64_t, core::LandmarkEstimate> landmarks_;
  StreamSequences sequences_;
  std::unordered_map<std::string, std::string> stream_openers_;  // Stream id -> principal.
  int open_streams_ = 0;
  struct Watcher {
    std::shared_ptr<UpdateQueue> queue;
    double min_pose_interval_s;
    // Per robot (one, or a team's): the robot time of the last pose sent, and whether thinning
    // skipped its latest pose (SendSkippedPoses sends it).
    std::vector<double> last_robot_time;
    std::vector<bool> behind;
  };
  std::vector<Watcher> watchers_;
  std::deque<TimedPose> trajectory_;  // The newest max_trajectory_poses published poses.
  // Each robot's newest pose on the trajectory (one robot, or a team's), what a step that did not
  // move it is told apart by.
  std::vector<std::optional<TimedPose>> newest_poses_;
  uint64_t trajectory_forgotten_ = 0;  // Poses dropped from its front.
  uint64_t trajectory_revisions_ = 0;  // Revisions applied (ReviseTrajectory).
  uint64_t applied_ = 0;  // Inputs applied so far (the snapshot holds the published count).
  uint64_t rejected_ = 0;
  uint64_t duplicates_ = 0;
  uint64_t retired_conflated_ = 0;
  bool final_published_ = false;
  // A commit that failed (its inputs unacknowledged); cleared once the journal takes input
  // again (RetryStorage). OpenStream refuses while it or the journal's failure() is set.
  core::Status commit_failure_;
  core::StageTimes stage_times_;
  core::PipelineCounts counts_;
  core::MapMaintenanceCounts maintenance_counts_;
  std::optional<double> effective_sample_size_;
  std::optional<int> pose_particle_count_;
  std::optional<core::RelocalizationStatus> relocalization_;
  int64_t skipped_updates_ = 0;
  core::ConsistencyReport consistency_;
  std::optional<core::CalibrationEstimate> calibration_;
  core::RevisitCounts revisit_counts_;
  core::StageTime worker_odometry_;
  core::StageTime worker_scan_;
  std::optional<TeamStats> team_stats_;

  // Batches handed to the journal and not yet delivered: the worker ends only when none is.
  std::mutex commit_mutex_;
  std::condition_variable commits_done_;
  int commits_in_flight_ = 0;

  std::mutex close_mutex_;
  bool started_ = false;  // Set by Start() before any other thread sees the session.
  // Worker only: input was handled since the last idle flush, which is due at idle_at_; a held
  // collation is tried again at collate_at_.
  bool idle_work_due_ = false;
  std::chrono::steady_clock::time_point idle_at_;
  std::chrono::steady_clock::time_point collate_at_;
  // Worker only: while a turn applies its inputs, the watchers its steps published to are woken
  // once at its end, so a watcher finds the whole turn queued (a paced one sends it as one).
  bool deferring_wakes_ = false;
  std::vector<std::shared_ptr<UpdateQueue>> deferred_wakes_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_SESSION_H_
