#include "server/session/session.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <limits>
#include <map>
#include <thread>

#include "core/eval/experiment.h"
#include "core/filter/ekf_slam.h"
#include "core/observation/range_bearing_model.h"
#include "core/sim/simulator.h"
#include "core/testing/valid_options.h"
#include "tests/support/test_deadlines.h"

namespace rsp::server {
namespace {

using rsp::testing::Valid;

// The first `seconds` of a simulated Case Study One run as one stream's inputs (scan before the
// odometry sample that covers it, as a robot would send them).
std::vector<SensorInput> SimulatedInputs(double seconds, const std::string& stream_id = "robot") {
  const core::Scenario scenario = core::CaseStudyOne();
  core::Simulator simulator(scenario, {}, 7);
  core::SimulationStep step;
  std::vector<SensorInput> inputs;
  while (simulator.Next(&step) && step.time < seconds) {
    if (step.scan) inputs.push_back({stream_id, inputs.size() + 1, {}, *step.scan, 0, {}});
    inputs.push_back({stream_id, inputs.size() + 1, {}, step.odometry, 0, {}});
  }
  return inputs;
}

std::shared_ptr<Session> MakeSession(SessionLimits limits = {}) {
  const core::Scenario scenario = core::CaseStudyOne();
  std::shared_ptr<Session> session;
  const core::Status status = Session::Create(
      "test", Valid(core::DefaultPipelineOptions(scenario)),
      {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, limits, &session);
  EXPECT_TRUE(status.ok()) << status.message();
  return session;
}

// Collects outcomes; lets a test wait until a sequence has been handled.
class RecordingSink : public OutcomeSink {
 public:
  void OnOutcome(const InputOutcome& outcome) override {
    std::lock_guard<std::mutex> lock(mutex_);
    outcomes_.push_back(outcome);
    last_ = outcome.sequence;
    changed_.notify_all();
  }
  void OnQueueSpace() override {
    std::lock_guard<std::mutex> lock(mutex_);
    ++space_;
    changed_.notify_all();
  }
  void WaitFor(uint64_t sequence) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return last_ >= sequence; });
  }
  void WaitForSpace() {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return space_ > 0; });
    --space_;
  }
  std::vector<InputOutcome> outcomes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return outcomes_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<InputOutcome> outcomes_;
  uint64_t last_ = 0;
  int space_ = 0;
};

// Pushes every input, waiting for room when the queue is full; with one_by_one, waits for each
// outcome (so the worker publishes after every input).
void Feed(Session* session, const std::vector<SensorInput>& inputs,
          const std::shared_ptr<RecordingSink>& sink, bool one_by_one = false) {
  for (const auto& input : inputs) {
    while (session->Enqueue(input, sink) == EnqueueResult::kFull) sink->WaitForSpace();
    if (one_by_one) sink->WaitFor(input.sequence);
  }
  if (!inputs.empty()) sink->WaitFor(inputs.back().sequence);
}

// Feeds inputs whose sequences may repeat or go back, waiting for each one's outcome.
void FeedCounting(Session* session, const std::vector<SensorInput>& inputs,
                  const std::shared_ptr<RecordingSink>& sink) {
  for (const auto& input : inputs) {
    const size_t before = sink->outcomes().size();
    while (session->Enqueue(input, sink) == EnqueueResult::kFull) sink->WaitForSpace();
    ASSERT_TRUE(testing::WaitFor([&] { return sink->outcomes().size() > before; },
                                 std::chrono::seconds(10)));
  }
}

// Waits until the published snapshot reflects `applied` inputs.
SessionSnapshot WaitPublished(const Session& session, uint64_t applied) {
  for (;;) {
    SessionSnapshot snapshot = session.Snapshot();
    if (snapshot.applied_messages >= applied) return snapshot;
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
}

// A watcher that reconstructs the map from its updates on its own thread.
class MapFollower {
 public:
  explicit MapFollower(Session* session, int delay_us = 0, double min_pose_interval_s = 0.0)
      : delay_us_(delay_us) {
    queue_ = session->AddWatcher([this] { wake_.notify_all(); }, min_pose_interval_s);
    thread_ = std::thread([this] { Run(); });
  }
  ~MapFollower() { Join(); }

  // Waits for the final update; the accessors below are for after this.
  void Join() {
    if (thread_.joinable()) thread_.join();
  }

  std::map<int64_t, Eigen::Vector2d> map() const { return map_; }
  core::Pose2 pose() const { return pose_; }
  int updates() const { return updates_; }

 private:
  void Run() {
    for (;;) {
      std::optional<SessionUpdate> update;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait_for(lock, std::chrono::milliseconds(5),
                       [&] { return (update = queue_->TryPop(true)).has_value(); });
      }
      if (!update) continue;
      if (update->snapshot) map_.clear();
      for (const auto& l : update->landmarks) map_[l.id] = l.position;
      for (const int64_t id : update->removed_landmarks) map_.erase(id);
      pose_ = update->pose.pose;
      ++updates_;
      if (update->final) return;
      if (delay_us_ > 0) std::this_thread::sleep_for(std::chrono::microseconds(delay_us_));
    }
  }

  const int delay_us_;
  std::shared_ptr<UpdateQueue> queue_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::map<int64_t, Eigen::Vector2d> map_;
  core::Pose2 pose_;
  int updates_ = 0;
  std::thread thread_;
};

std::map<int64_t, Eigen::Vector2d> MapOf(const SessionSnapshot& snapshot) {
  std::map<int64_t, Eigen::Vector2d> map;
  for (const auto& l : snapshot.estimate.landmarks) map[l.id] = l.position;
  return map;
}

TEST(SessionTest, AppliesInputsInOrderAndSkipsResentDuplicates) {
  auto session = MakeSession();
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(10.0);
  const std::vector<SensorInput> first(inputs.begin(), inputs.begin() + 500);
  Feed(session.get(), first, sink);
  EXPECT_EQ(session->LastSequence("robot"), 500u);
  // The link broke after 500 but the client did not see the acks: it resends from 400.
  Feed(session.get(), {inputs.begin() + 399, inputs.end()}, sink);
  const auto outcomes = sink->outcomes();
  int duplicates = 0;
  for (const auto& outcome : outcomes) {
    EXPECT_TRUE(outcome.status.ok()) << outcome.status.message();
    duplicates += outcome.duplicate;
  }
  EXPECT_EQ(duplicates, 101);
  EXPECT_EQ(session->Stats().duplicate_messages, 101u);
  const SessionSnapshot resumed = WaitPublished(*session, inputs.size());
  EXPECT_EQ(resumed.applied_messages, inputs.size());

  // The same inputs once each give the very same estimate.
  auto reference = MakeSession();
  Feed(reference.get(), inputs, std::make_shared<RecordingSink>());
  const SessionSnapshot once = WaitPublished(*reference, inputs.size());
  EXPECT_EQ(resumed.estimate.pose.pose.vector(), once.estimate.pose.pose.vector());
  EXPECT_EQ(MapOf(resumed), MapOf(once));
}

TEST(SessionTest, AJumpIsReportedAndAReusedNumberIsRefusedNotTakenForADuplicate) {
  auto session = MakeSession();
  auto sink = std::make_shared<RecordingSink>();
  auto inputs = SimulatedInputs(3.0);
  ASSERT_GT(inputs.size(), 120u);
  for (auto& input : inputs) input.digest = 1000 + input.sequence;  // Each message its bytes.
  Feed(session.get(), {inputs.begin(), inputs.begin() + 100}, sink);
  // The owner's client jumps far ahead (within --max-sequence-gap), then the robot goes on.
  SensorInput ahead = inputs[100];
  ahead.sequence = 400;
  Feed(session.get(), {ahead}, sink);
  FeedCounting(session.get(), {inputs.begin() + 100, inputs.begin() + 110}, sink);
  auto outcomes = sink->outcomes();
  ASSERT_EQ(outcomes.size(), 111u);
  EXPECT_TRUE(outcomes[100].status.ok()) << outcomes[100].status.message();
  EXPECT_EQ(outcomes[100].skipped_first, 101u);
  EXPECT_EQ(outcomes[100].skipped_last, 399u);
  for (size_t k = 101; k < outcomes.size(); ++k) {
    EXPECT_FALSE(outcomes[k].duplicate) << "sequence " << outcomes[k].sequence;
    EXPECT_EQ(outcomes[k].status.code(), core::StatusCode::kFailedPrecondition);
    EXPECT_NE(outcomes[k].status.message().find("jumped over"), std::string::npos);
  }
  // An exact re-send is a duplicate; other bytes under a handled number are refused.
  SensorInput reused = inputs[49];
  reused.digest = 7;
  FeedCounting(session.get(), {ahead, inputs[49], reused}, sink);
  outcomes = sink->outcomes();
  ASSERT_EQ(outcomes.size(), 114u);
  EXPECT_TRUE(outcomes[111].duplicate);
  EXPECT_TRUE(outcomes[112].duplicate);
  EXPECT_FALSE(outcomes[113].duplicate);
  EXPECT_EQ(outcomes[113].status.code(), core::StatusCode::kAlreadyExists);
  const SessionStats stats = session->Stats();
  EXPECT_EQ(stats.skipped_sequences, 299u);
  EXPECT_EQ(stats.duplicate_messages, 2u);
  EXPECT_EQ(stats.rejected_messages, 11u);
  EXPECT_EQ(stats.applied_messages, 101u);
  EXPECT_EQ(session->LastSequence("robot"), 400u);
}

TEST(SessionTest, AnUnrecordedRejectionLeavesTheSequenceForTheResend) {
  auto session = MakeSession();
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(1.0);
  Feed(session.get(), {inputs.begin(), inputs.begin() + 10}, sink);
  SensorInput limited = inputs[10];
  limited.unrecorded = true;
  limited.rejected = core::Status::ResourceExhausted("over the rate limit");
  FeedCounting(session.get(), {limited}, sink);
  EXPECT_EQ(sink->outcomes().back().status.code(), core::StatusCode::kResourceExhausted);
  EXPECT_EQ(session->LastSequence("robot"), 10u);
  FeedCounting(session.get(), {inputs[10]}, sink);  // Sent again once the limit allows.
  EXPECT_TRUE(sink->outcomes().back().status.ok());
  EXPECT_FALSE(sink->outcomes().back().duplicate);
  EXPECT_EQ(session->Stats().applied_messages, 11u);
}

// A worker busy with a long queue of costly inputs stops within one input's time when the
// session closes (DeleteSession, SIGTERM); what it had not applied is not acknowledged.
TEST(SessionTest, ClosingStopsAfterTheInputBeingAppliedAndAcknowledgesNoneOfTheQueued) {
  const core::Scenario scenario = core::CaseStudyOne();
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = core::Algorithm::kMpf;
  options.particles.pose_particles = 3000;  // Each step some milliseconds: the queue, seconds.
  std::shared_ptr<Session> session;
  ASSERT_TRUE(Session::Create("busy", Valid(options),
                              {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, {},
                              &session)
                  .ok());
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(60.0);
  size_t queued = 0;
  for (const auto& input : inputs) {
    if (session->Enqueue(input, sink) != EnqueueResult::kQueued) break;
    ++queued;
  }
  ASSERT_GT(queued, 2000u);
  sink->WaitFor(1);  // The worker is busy.
  const auto start = std::chrono::steady_clock::now();
  session->Close();
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_LT(took, testing::Scaled(std::chrono::seconds(2))) << "Close drained the queue";
  const auto outcomes = sink->outcomes();
  ASSERT_EQ(outcomes.size(), queued) << "every queued input has its outcome";
  size_t applied = 0, unacknowledged = 0;
  for (const auto& outcome : outcomes) {
    if (outcome.unacknowledged) {
      ++unacknowledged;
      EXPECT_EQ(outcome.status.code(), core::StatusCode::kUnavailable);
    } else {
      EXPECT_EQ(unacknowledged, 0u) << "an input applied after one that was abandoned";
      ++applied;
    }
  }
  EXPECT_GT(unacknowledged, queued / 2);
  EXPECT_EQ(session->Stats().applied_messages, applied);
}

TEST(SessionTest, TrajectoryPagesGiveEveryPublishedPoseAndForgetOnlyTheOldest) {
  SessionLimits limits;
  limits.max_trajectory_poses = 300;
  auto session = MakeSession(limits);
  const auto inputs = SimulatedInputs(5.0);
  Feed(session.get(), inputs, std::make_shared<RecordingSink>());
  const SessionSnapshot last = WaitPublished(*session, inputs.size());
  const TrajectoryPage all = session->Trajectory(0, 1000);
  ASSERT_EQ(all.poses.size(), 300u);
  EXPECT_GT(all.total, 300u) << "more poses were published than are kept";
  EXPECT_EQ(all.oldest_index, all.total - 300);
  EXPECT_EQ(all.first_index, all.oldest_index);
  EXPECT_EQ(all.poses.back().robot_time, last.estimate.time);
  EXPECT_EQ(all.poses.back().pose.vector(), last.estimate.pose.pose.vector());
  for (size_t i = 1; i < all.poses.size(); ++i) {
    EXPECT_LE(all.poses[i - 1].robot_time, all.poses[i].robot_time);
  }
  // Pages join without gap or overlap.
  const TrajectoryPage first = session->Trajectory(all.oldest_index, 120);
  const TrajectoryPage second = session->Trajectory(first.first_index + 120, 1000);
  ASSERT_EQ(first.poses.size() + second.poses.size(), 300u);
  EXPECT_EQ(first.poses[119].robot_time, all.poses[119].robot_time);
  EXPECT_EQ(second.poses[0].robot_time, all.poses[120].robot_time);
  EXPECT_TRUE(session->Trajectory(all.total + 5, 10).poses.empty());
}

TEST(SessionTest, RejectedInputsReportTheirReasonAndChangeNothing) {
  auto session = MakeSession();
  auto sink = std::make_shared<RecordingSink>();
  auto inputs = SimulatedInputs(3.0);
  Feed(session.get(), inputs, sink);
  const SessionSnapshot before = WaitPublished(*session, inputs.size());
  core::OdometryPose backwards = std::get<core::OdometryPose>(inputs.back().payload);
  backwards.time -= 1.0;
  core::LaserScan nan_scan;
  nan_scan.time = 100.0;
  SensorInput undecodable{
      "robot", inputs.size() + 3, core::Status::InvalidArgument("garbled"), {}, 0, {}};
  Feed(session.get(),
       {{"robot", inputs.size() + 1, {}, backwards, 0, {}},
        {"robot", inputs.size() + 2, {}, nan_scan, 0, {}},
        undecodable},
       sink);
  const auto outcomes = sink->outcomes();
  ASSERT_GE(outcomes.size(), 3u);
  EXPECT_EQ(outcomes[outcomes.size() - 3].status.code(), core::StatusCode::kFailedPrecondition);
  EXPECT_EQ(outcomes[outcomes.size() - 2].status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_EQ(outcomes[outcomes.size() - 1].status.message(), "garbled");
  EXPECT_EQ(session->Stats().rejected_messages, 3u);
  EXPECT_EQ(session->Snapshot().estimate.pose.pose.vector(), before.estimate.pose.pose.vector());
  EXPECT_EQ(session->LastSequence("robot"), inputs.size() + 3);
}

TEST(SessionTest, EveryWatcherEndsWithTheFinalMapAndASlowOneIsConflatedNotWaitedFor) {
  auto session = MakeSession({4096, 4});
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(30.0);
  const size_t half = inputs.size() / 2;
  MapFollower early(session.get());
  MapFollower slow(session.get(), /*delay_us=*/3000);
  Feed(session.get(), {inputs.begin(), inputs.begin() + half}, sink, /*one_by_one=*/true);
  MapFollower late(session.get());
  Feed(session.get(), {inputs.begin() + half, inputs.end()}, sink, /*one_by_one=*/true);
  session->Close();  // Applies everything, then sends the final update that ends each follower.
  const SessionSnapshot final_state = session->Snapshot();
  ASSERT_EQ(final_state.applied_messages, inputs.size());
  ASSERT_GT(final_state.estimate.landmarks.size(), 0u);
  for (MapFollower* follower : {&early, &slow, &late}) {
    follower->Join();
    EXPECT_EQ(follower->map(), MapOf(final_state));
    EXPECT_EQ(follower->pose().vector(), final_state.estimate.pose.pose.vector());
  }
  EXPECT_GT(session->Stats().conflated_updates, 0u);
  EXPECT_LT(slow.updates(), early.updates());
  std::printf("updates seen: early %d, slow %d, late %d\n", early.updates(), slow.updates(),
              late.updates());
}

TEST(SessionTest, RateLimitedWatcherGetsEveryMapChangeButFewerPoses) {
  auto session = MakeSession({4096, 1 << 20});  // Queues never conflate here: counts are exact.
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(20.0);
  MapFollower every_step(session.get());
  MapFollower thinned(session.get(), 0, /*min_pose_interval_s=*/0.5);
  Feed(session.get(), inputs, sink, /*one_by_one=*/true);
  session->Close();
  every_step.Join();
  thinned.Join();
  const SessionSnapshot final_state = session->Snapshot();
  EXPECT_EQ(thinned.map(), MapOf(final_state));
  EXPECT_EQ(thinned.pose().vector(), final_state.estimate.pose.pose.vector());
  // ~2000 odometry steps and ~200 scans: every scan's map change, and poses at 2 Hz.
  EXPECT_GT(every_step.updates(), 2000);
  EXPECT_LT(thinned.updates(), 300);
  EXPECT_GT(thinned.updates(), 150);
}

// Thinning never leaves a watcher on a stale pose: once the input pauses it gets the latest.
TEST(SessionTest, RateLimitedWatcherGetsTheLatestPoseWhenTheInputPauses) {
  auto session = MakeSession({4096, 1 << 20});
  auto sink = std::make_shared<RecordingSink>();
  const auto watcher = session->AddWatcher([] {}, /*min_pose_interval_s=*/1e6);
  const auto inputs = SimulatedInputs(3.0);
  Feed(session.get(), inputs, sink);
  const SessionSnapshot now = WaitPublished(*session, inputs.size());
  std::optional<SessionUpdate> last;
  for (int k = 0; k < 200 && !(last && last->applied_messages == inputs.size()); ++k) {
    while (auto update = watcher->TryPop(false)) last = update;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->applied_messages, inputs.size());
  EXPECT_EQ(last->pose.pose.vector(), now.estimate.pose.pose.vector());
  EXPECT_FALSE(last->final);  // The session goes on.
  session->RemoveWatcher(watcher);
}

TEST(SessionTest, LateWatcherStartsWithASnapshotOfTheMapAtThatTime) {
  auto session = MakeSession();
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(10.0);
  Feed(session.get(), inputs, sink);
  const SessionSnapshot now = WaitPublished(*session, inputs.size());
  const auto watcher = session->AddWatcher([] {});
  const auto first = watcher->TryPop(false);
  ASSERT_TRUE(first.has_value());
  EXPECT_TRUE(first->snapshot);
  EXPECT_EQ(first->applied_messages, now.applied_messages);
  EXPECT_EQ(first->pose.pose.vector(), now.estimate.pose.pose.vector());
  ASSERT_EQ(first->landmarks.size(), now.estimate.landmarks.size());
  for (size_t k = 0; k < now.estimate.landmarks.size(); ++k) {
    EXPECT_EQ(first->landmarks[k].position, now.estimate.landmarks[k].position);
    EXPECT_EQ(first->landmarks[k].covariance, now.estimate.landmarks[k].covariance);
  }
  // The snapshot carries the estimate's health, as GetStats has it.
  ASSERT_TRUE(first->consistency.has_value());
  EXPECT_EQ(first->consistency->reason, session->Stats().consistency.reason);
  EXPECT_GT(first->consistency->nis_samples, 0);
  session->RemoveWatcher(watcher);
}

TEST(SessionTest, AWatcherHearsEveryChangeOfTheHealthState) {
  // A monitor with a small window and tight bounds (NIS, bias): its state flips between CONSISTENT
  // and DEGRADED, and each change reaches the watcher in the update where it happened.
  const core::Scenario scenario = core::CaseStudyOne();
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.consistency.window = 4;
  options.consistency.min_samples = 2;
  options.consistency.confidence = 0.6;
  options.consistency.bias_sigmas = 0.5;
  SessionLimits limits;
  limits.watcher_queue_capacity = 1 << 20;  // Never conflated (a slow one hears the latest).
  std::shared_ptr<Session> session;
  ASSERT_TRUE(Session::Create("test", Valid(options),
                              {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, limits,
                              &session)
                  .ok());
  const auto watcher = session->AddWatcher([] {});
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(20.0);
  Feed(session.get(), inputs, sink);
  WaitPublished(*session, inputs.size());
  int64_t changes_heard = 0;
  std::optional<core::HealthState> last;
  while (const auto update = watcher->TryPop(false)) {
    if (!update->consistency) continue;
    if (last && *last != update->consistency->state) ++changes_heard;
    last = update->consistency->state;
  }
  const SessionStats stats = session->Stats();
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(*last, stats.consistency.state);
  EXPECT_EQ(changes_heard, stats.consistency.state_changes);
  EXPECT_GT(changes_heard, 2);
  session->RemoveWatcher(watcher);
}

TEST(SessionTest, FullQueueRefusesWithoutBlockingAndSignalsSpace) {
  auto session = MakeSession({8, 4});
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(20.0);
  int full = 0;
  for (const auto& input : inputs) {
    while (session->Enqueue(input, sink) == EnqueueResult::kFull) {
      ++full;
      sink->WaitForSpace();
    }
  }
  sink->WaitFor(inputs.back().sequence);
  EXPECT_GT(full, 0);
  EXPECT_EQ(session->Stats().queue_capacity, 8);
  EXPECT_EQ(WaitPublished(*session, inputs.size()).applied_messages, inputs.size());
}

// A message's inputs go into the queue all together or not at all, and a batch larger than the
// whole queue still goes when the queue is empty: every input applied in order, none twice.
TEST(SessionTest, ABatchIsQueuedWholeAndOneLargerThanTheQueueGoesIntoAnEmptyOne) {
  auto session = MakeSession({8, 4});
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(10.0);
  int full = 0;
  for (size_t first = 0; first < inputs.size(); first += 13) {  // 13: over the capacity of 8.
    std::vector<SensorInput> batch(inputs.begin() + first,
                                   inputs.begin() + std::min(first + 13, inputs.size()));
    const size_t size = batch.size();
    for (;;) {
      const EnqueueResult result = session->Enqueue(&batch, sink);
      if (result == EnqueueResult::kQueued) break;
      ASSERT_EQ(result, EnqueueResult::kFull);
      ASSERT_EQ(batch.size(), size);  // Refused whole: still the caller's.
      ++full;
      sink->WaitForSpace();
    }
    EXPECT_TRUE(batch.empty());
  }
  sink->WaitFor(inputs.back().sequence);
  EXPECT_GT(full, 0);
  const std::vector<InputOutcome> outcomes = sink->outcomes();
  ASSERT_EQ(outcomes.size(), inputs.size());
  for (size_t k = 0; k < outcomes.size(); ++k) {
    EXPECT_EQ(outcomes[k].sequence, k + 1);
    EXPECT_TRUE(outcomes[k].status.ok()) << outcomes[k].status.message();
  }
  EXPECT_EQ(WaitPublished(*session, inputs.size()).applied_messages, inputs.size());
}

TEST(SessionTest, ClosedSessionRefusesInputAndSessionsRunConcurrently) {
  std::vector<std::shared_ptr<Session>> sessions;
  for (int k = 0; k < 4; ++k) sessions.push_back(MakeSession());
  const auto inputs = SimulatedInputs(15.0);
  std::vector<std::thread> producers;
  for (auto& session : sessions) {
    producers.emplace_back([&, session] {
      MapFollower follower(session.get());
      Feed(session.get(), inputs, std::make_shared<RecordingSink>());
      session->Close();
      follower.Join();
      EXPECT_EQ(follower.map(), MapOf(session->Snapshot()));
    });
  }
  for (auto& producer : producers) producer.join();
  for (auto& session : sessions) {
    EXPECT_EQ(session->Snapshot().applied_messages, inputs.size());
    EXPECT_EQ(session->Enqueue(inputs.front(), nullptr), EnqueueResult::kClosed);
  }
  // Identical input, identical estimate, whatever the interleaving of the sessions' threads.
  EXPECT_EQ(sessions[0]->Snapshot().estimate.pose.pose.vector(),
            sessions[3]->Snapshot().estimate.pose.pose.vector());
}

// Eight sessions on one worker thread, fed at once from eight threads and one of them closed
// midway: every other applies all its inputs in order and ends with the estimate of a session
// alone; the closed one stops (Close returns within its turn) and refuses input after.
TEST(SessionTest, SessionsSharingOneWorkerEachApplyEveryInputInOrder) {
  SessionLimits limits;
  limits.workers = std::make_shared<WorkerPool>(1);
  const auto inputs = SimulatedInputs(10.0);
  auto alone = MakeSession();
  Feed(alone.get(), inputs, std::make_shared<RecordingSink>());
  const SessionSnapshot reference = WaitPublished(*alone, inputs.size());
  std::vector<std::shared_ptr<Session>> sessions;
  for (int k = 0; k < 8; ++k) sessions.push_back(MakeSession(limits));
  std::vector<std::shared_ptr<RecordingSink>> sinks;
  for (size_t k = 0; k < sessions.size(); ++k) sinks.push_back(std::make_shared<RecordingSink>());
  std::vector<std::thread> producers;
  for (size_t k = 0; k < sessions.size(); ++k) {
    producers.emplace_back([&, k] {
      if (k > 0) {
        Feed(sessions[k].get(), inputs, sinks[k]);
        return;
      }
      const std::vector<SensorInput> half(inputs.begin(), inputs.begin() + inputs.size() / 2);
      Feed(sessions[k].get(), half, sinks[k]);
      sessions[k]->Close();
    });
  }
  for (auto& producer : producers) producer.join();
  EXPECT_EQ(sessions[0]->Enqueue(inputs.back(), nullptr), EnqueueResult::kClosed);
  for (size_t k = 1; k < sessions.size(); ++k) {
    const SessionSnapshot snapshot = WaitPublished(*sessions[k], inputs.size());
    EXPECT_EQ(MapOf(snapshot), MapOf(reference)) << "session " << k;
    EXPECT_EQ(snapshot.estimate.pose.pose.vector(), reference.estimate.pose.pose.vector());
    const std::vector<InputOutcome> outcomes = sinks[k]->outcomes();
    ASSERT_EQ(outcomes.size(), inputs.size());
    for (size_t n = 0; n < outcomes.size(); ++n) ASSERT_EQ(outcomes[n].sequence, n + 1);
  }
  for (auto& session : sessions) session->Close();
}

// An EKF that, like a smoother, revises its past: after each correction it says every pose
// from `from_time` on is shifted by 1 m in x.
class RevisingFilter : public core::EkfSlam {
 public:
  using EkfSlam::EkfSlam;
  core::Status Update(const std::vector<core::RangeBearing>& observations,
                      const std::vector<core::Match>& matches) override {
    ++updates_;
    return EkfSlam::Update(observations, matches);
  }
  std::optional<core::TrajectoryRevision> TakeTrajectoryRevision() override {
    if (updates_ != 5 || revised_) return std::nullopt;
    revised_ = true;
    core::TrajectoryRevision revision;
    revision.from_time = 0.2;
    for (double t = 0.2; t <= 0.45; t += 0.05) {
      revision.poses.push_back({{0, t}, core::Pose2{1.0 + t, 0.0, 0.0}});
    }
    return revision;
  }

 private:
  int updates_ = 0;
  bool revised_ = false;
};

TEST(SessionTest, RevisedPastPosesReachTheTrajectoryAndEveryWatcher) {
  const core::Scenario scenario = core::CaseStudyOne();
  const core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  const core::PoseEstimate initial{scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  core::PipelineStages stages = core::MakePipelineStages(options, initial);
  stages.filter =
      std::make_unique<RevisingFilter>(initial, stages.motion_model, options.motion.noise,
                                       core::RangeBearingModel(options.laser.robot_T_sensor));
  auto session = Session::Create(
      "revising", std::make_unique<core::SlamPipeline>(options, std::move(stages)), initial, {});
  auto watcher = session->AddWatcher(nullptr);
  Feed(session.get(), SimulatedInputs(2.0), std::make_shared<RecordingSink>());
  session->Close();
  std::optional<uint64_t> revised_from;
  while (auto update = watcher->TryPop(false)) {
    if (update->trajectory_revised_from) revised_from = update->trajectory_revised_from;
  }
  ASSERT_TRUE(revised_from.has_value());
  const TrajectoryPage page = session->Trajectory(*revised_from, 6);
  ASSERT_EQ(page.poses.size(), 6u);
  for (const auto& pose : page.poses) {
    EXPECT_GE(pose.robot_time, 0.2);
    EXPECT_DOUBLE_EQ(pose.pose.x, 1.0 + pose.robot_time);
  }
  const TrajectoryPage before = session->Trajectory(*revised_from - 1, 1);
  ASSERT_EQ(before.poses.size(), 1u);
  EXPECT_LT(before.poses[0].robot_time, 0.2);
}

// The smoother revises its keyframes up to the newest, which is the pose it publishes: that pose
// is on the trajectory once, not again after the revision.
TEST(SessionTest, ARevisionEndingAtTheCurrentPoseDoesNotRepeatIt) {
  const core::Scenario scenario = core::CaseStudyOne();
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = core::Algorithm::kSmoother;
  std::shared_ptr<Session> session;
  ASSERT_TRUE(Session::Create("smoother", Valid(options),
                              {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, {},
                              &session)
                  .ok());
  Feed(session.get(), SimulatedInputs(3.0), std::make_shared<RecordingSink>());
  ASSERT_GT(session->Stats().trajectory_revisions, 0u);
  const TrajectoryPage all = session->Trajectory(0, 1 << 20);
  for (size_t k = 1; k < all.poses.size(); ++k) {
    const TimedPose &a = all.poses[k - 1], &b = all.poses[k];
    EXPECT_FALSE(a.robot_time == b.robot_time && a.pose.x == b.pose.x && a.pose.y == b.pose.y &&
                 a.pose.theta == b.pose.theta)
        << "pose " << k << " repeats the one before it, at " << b.robot_time << " s";
  }
}

TEST(SessionTest, InputForAnotherRobotIsRejectedAndTheSessionGoesOn) {
  auto session = MakeSession();
  auto inputs = SimulatedInputs(1.0);
  inputs[3].robot_id = 2;
  auto sink = std::make_shared<RecordingSink>();
  Feed(session.get(), inputs, sink);
  sink->WaitFor(inputs.back().sequence);
  const auto outcomes = sink->outcomes();
  EXPECT_EQ(outcomes[3].status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(outcomes[3].status.message().find("robot_id 2"), std::string::npos);
  EXPECT_EQ(session->Stats().rejected_messages, 1u);
  EXPECT_EQ(WaitPublished(*session, inputs.size() - 1).applied_messages, inputs.size() - 1);
}

TEST(SessionTest, WorkerTimeIsCountedPerInputKindAndSummaryMatchesTheMap) {
  auto session = MakeSession();
  const auto inputs = SimulatedInputs(5.0);
  Feed(session.get(), inputs, std::make_shared<RecordingSink>());
  session->Close();
  const SessionStats stats = session->Stats();
  EXPECT_EQ(static_cast<uint64_t>(stats.worker_odometry.count + stats.worker_scan.count),
            inputs.size());
  EXPECT_GT(stats.worker_scan.count, 0);
  const SessionSnapshot snapshot = session->Snapshot();
  int confirmed = 0;
  for (const auto& landmark : snapshot.estimate.landmarks) {
    confirmed += landmark.status == core::LandmarkStatus::kConfirmed;
  }
  EXPECT_GT(confirmed, 0);
  EXPECT_EQ(session->Summary().confirmed_landmarks, confirmed);
  EXPECT_EQ(stats.landmarks, confirmed);
}

TEST(SessionTest, AStreamIdIsBounded) {
  auto session = MakeSession();
  const core::Status status = session->OpenStream(std::string(1 << 20, 's'), "robot", 0);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("at most 128 bytes, got 1048576"), std::string::npos)
      << status.message();
  EXPECT_LT(status.message().size(), 200u) << "the id is not echoed";
  EXPECT_TRUE(session->OpenStream(std::string(kMaxStreamIdBytes, 's'), "robot", 0).ok());
  session->CloseStream();
}
}  // namespace
}  // namespace rsp::server

namespace rsp::server {
namespace {

// A journal in memory: every input and every snapshot the session hands it.
class MemoryJournal : public InputJournal {
 public:
  explicit MemoryJournal(uint64_t snapshot_every) : snapshot_every_(snapshot_every) {}
  core::Status Append(const SensorInput& input) override {
    inputs.push_back(input);
    return core::Status::Ok();
  }
  void Commit(std::function<void(core::Status)> done) override { done(core::Status::Ok()); }
  bool SnapshotDue(bool) const override {
    return inputs.size() - last_snapshot_ >= snapshot_every_;
  }
  void Snapshot(std::string state) override {
    last_snapshot_ = inputs.size();
    snapshots.emplace_back(inputs.size(), std::move(state));
  }

  std::vector<SensorInput> inputs;
  std::vector<std::pair<size_t, std::string>> snapshots;  // (inputs before it, state)

 private:
  const uint64_t snapshot_every_;
  size_t last_snapshot_ = 0;
};

// A message refused over a rate limit is not journaled: a replay must not hold it, and its
// sequence stays free for the resend.
TEST(SessionJournalTest, AnUnrecordedRejectionIsNotJournaled) {
  const core::Scenario scenario = core::CaseStudyOne();
  auto journal = std::make_shared<MemoryJournal>(1 << 20);
  std::shared_ptr<Session> session;
  ASSERT_TRUE(Session::Create("a", Valid(core::DefaultPipelineOptions(scenario)),
                              {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, {},
                              &session, {journal, {}})
                  .ok());
  auto sink = std::make_shared<RecordingSink>();
  const auto inputs = SimulatedInputs(1.0);
  Feed(session.get(), {inputs.begin(), inputs.begin() + 5}, sink);
  SensorInput limited = inputs[5];
  limited.unrecorded = true;
  limited.rejected = core::Status::ResourceExhausted("over the rate limit");
  FeedCounting(session.get(), {limited, inputs[5]}, sink);
  session->Close();
  ASSERT_EQ(journal->inputs.size(), 6u);
  for (size_t k = 0; k < journal->inputs.size(); ++k) {
    EXPECT_TRUE(journal->inputs[k].rejected.ok()) << k;
    EXPECT_EQ(journal->inputs[k].sequence, k + 1);
  }
}

bool SameMap(const SessionSnapshot& a, const SessionSnapshot& b) {
  if (a.applied_messages != b.applied_messages || a.estimate.time != b.estimate.time ||
      a.estimate.pose.pose.vector() != b.estimate.pose.pose.vector() ||
      a.estimate.pose.covariance != b.estimate.pose.covariance ||
      a.estimate.landmarks.size() != b.estimate.landmarks.size()) {
    return false;
  }
  for (size_t k = 0; k < a.estimate.landmarks.size(); ++k) {
    const auto &p = a.estimate.landmarks[k], &q = b.estimate.landmarks[k];
    if (p.id != q.id || p.position != q.position || p.covariance != q.covariance ||
        p.status != q.status || p.sightings != q.sightings || p.known_id != q.known_id) {
      return false;
    }
  }
  return true;
}

// An algorithm, and for the EKF whether its observability constraint (and the state it keeps)
// is on, or whether it runs compressed.
struct SnapshotCase {
  core::Algorithm algorithm;
  bool constrained = false;
  bool compressed = false;
};

core::PipelineOptions SnapshotOptions(const core::Scenario& scenario, SnapshotCase c) {
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = c.algorithm;
  options.particles.pose_particles = 40;
  if (c.constrained) options.ekf.observability_constraint_heading_sigma_rad = 0.2;
  if (c.compressed) {  // Areas far smaller than the loop: snapshots fall inside areas.
    options.ekf.compressed.enabled = true;
    options.ekf.compressed.area_radius_m = scenario.laser.max_range_m + 0.7;
  }
  return options;
}

class SessionSnapshotTest : public ::testing::TestWithParam<SnapshotCase> {};

// A session restored from a snapshot taken mid-run, and given the inputs after it, ends bit for
// bit as the session that ran through: map, pose, counts, trajectory.
TEST_P(SessionSnapshotTest, RestoredFromAMidRunSnapshotItEndsBitForBitAsTheUninterruptedRun) {
  const core::Scenario scenario = core::CaseStudyOne();
  const core::PipelineOptions options = SnapshotOptions(scenario, GetParam());
  const core::PoseEstimate initial{scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  const std::vector<SensorInput> inputs = SimulatedInputs(60.0);

  auto journal = std::make_shared<MemoryJournal>(1500);
  std::shared_ptr<Session> original;
  ASSERT_TRUE(Session::Create("a", Valid(options), initial, {}, &original, {journal, {}}).ok());
  Feed(original.get(), inputs, std::make_shared<RecordingSink>(), /*one_by_one=*/true);
  original->Close();
  ASSERT_GE(journal->snapshots.size(), 2u);
  ASSERT_EQ(journal->inputs.size(), inputs.size());

  // Not a structured binding: C++17 lambdas cannot capture one (clang holds to it).
  const auto& snapshot = journal->snapshots[journal->snapshots.size() / 2];
  const size_t taken_after = snapshot.first;
  const std::string& state = snapshot.second;
  SCOPED_TRACE("snapshot after " + std::to_string(taken_after) + " of " +
               std::to_string(inputs.size()) + " inputs");
  size_t replayed = 0;
  JournalReplay replay = [&](const auto& load, const auto& apply) {
    RSP_RETURN_IF_ERROR(load(state));
    for (size_t k = taken_after; k < journal->inputs.size(); ++k, ++replayed) {
      apply(journal->inputs[k]);
    }
    return core::Status::Ok();
  };
  std::shared_ptr<Session> restored;
  const core::Status status =
      Session::Create("a", Valid(options), initial, {}, &restored, {nullptr, replay});
  ASSERT_TRUE(status.ok()) << status.message();
  restored->Close();
  EXPECT_EQ(replayed, inputs.size() - taken_after);
  EXPECT_TRUE(SameMap(restored->Snapshot(), original->Snapshot()));
  EXPECT_EQ(restored->Stats().counts.corrections, original->Stats().counts.corrections);
  EXPECT_EQ(restored->LastSequence("robot"), inputs.size());
  const TrajectoryPage a = original->Trajectory(0, 1 << 20), b = restored->Trajectory(0, 1 << 20);
  ASSERT_EQ(a.total, b.total);
  for (size_t k = 0; k < a.poses.size(); ++k) {
    ASSERT_EQ(a.poses[k].robot_time, b.poses[k].robot_time) << k;
    ASSERT_EQ(a.poses[k].pose.vector(), b.poses[k].pose.vector()) << k;
  }
}

TEST_P(SessionSnapshotTest, TruncatedExtendedOrMislabelledSnapshotsAreRefusedAsDataLoss) {
  const core::Scenario scenario = core::CaseStudyOne();
  const core::PipelineOptions options = SnapshotOptions(scenario, GetParam());
  const core::PoseEstimate initial{scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  auto journal = std::make_shared<MemoryJournal>(500);
  std::shared_ptr<Session> original;
  ASSERT_TRUE(Session::Create("a", Valid(options), initial, {}, &original, {journal, {}}).ok());
  Feed(original.get(), SimulatedInputs(10.0), std::make_shared<RecordingSink>());
  original->Close();
  ASSERT_FALSE(journal->snapshots.empty());
  const std::string& state = journal->snapshots.back().second;
  for (const std::string& damaged :
       {state.substr(0, state.size() / 2), state + "x", std::string("\x02\0\0\0", 4) + state}) {
    std::shared_ptr<Session> session;
    const core::Status status =
        Session::Create("a", Valid(options), initial, {}, &session,
                        {nullptr, [&](const auto& load, const auto&) { return load(damaged); }});
    EXPECT_EQ(status.code(), core::StatusCode::kDataLoss) << status.message();
  }
}

std::string SnapshotCaseName(const ::testing::TestParamInfo<SnapshotCase>& info) {
  return std::string(core::AlgorithmName(info.param.algorithm)) +
         (info.param.constrained ? "_constrained" : "") +
         (info.param.compressed ? "_compressed" : "");
}

// The EKF's observability constraint keeps state of its own (the rotation directions), which a
// snapshot must carry. Registered first, as it once exposed the smoother's restore depending on
// the process's history (its window covariance took Ceres's parameter blocks in address order).
INSTANTIATE_TEST_SUITE_P(ConstrainedEkf, SessionSnapshotTest,
                         ::testing::Values(SnapshotCase{core::Algorithm::kEkf, true}),
                         SnapshotCaseName);
INSTANTIATE_TEST_SUITE_P(EveryAlgorithm, SessionSnapshotTest,
                         ::testing::Values(SnapshotCase{core::Algorithm::kEkf},
                                           SnapshotCase{core::Algorithm::kMpf},
                                           SnapshotCase{core::Algorithm::kFastSlam2},
                                           SnapshotCase{core::Algorithm::kSmoother}),
                         SnapshotCaseName);
// The compressed EKF's snapshot: the whole map as of its last global update, the area's filter
// and its ledger.
INSTANTIATE_TEST_SUITE_P(CompressedEkf, SessionSnapshotTest,
                         ::testing::Values(SnapshotCase{core::Algorithm::kEkf, false, true}),
                         SnapshotCaseName);

}  // namespace
}  // namespace rsp::server
