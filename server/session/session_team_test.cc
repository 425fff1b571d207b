// A session hosting a team of robots: inputs of several streams applied in robot-time order,
// each robot's pose published and read back, the team saved and restored.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <random>
#include <set>

#include "core/common/state_io.h"
#include "core/eval/experiment.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/team_pipeline.h"
#include "core/sim/simulator.h"
#include "core/testing/valid_options.h"
#include "server/session/session.h"
#include "tests/support/team_scenario.h"
#include "tests/support/test_deadlines.h"

namespace rsp::server {
namespace {

using rsp::testing::Ahead;
using rsp::testing::Valid;

// Two robots on the loop, `seconds` of it: robot 0 0.6 m ahead of robot 1, which sights it at
// each of its scans when it is in range. Each robot's inputs are a
// stream of their own ("robot-0", "robot-1"), numbered from 1.
struct TwoRobotWorld {
  explicit TwoRobotWorld(double seconds) {
    const core::Scenario scenarios[2] = {Ahead(0.6), core::CaseStudyOne()};
    options = core::DefaultPipelineOptions(scenarios[0]);
    core::Simulator simulators[2] = {{scenarios[0], {}, 21}, {scenarios[1], {}, 22}};
    for (int r = 0; r < 2; ++r) {
      team.starts.push_back({scenarios[r].initial_pose, Eigen::Matrix3d::Identity() * 1e-8});
    }
    const core::RangeBearingModel sensor(options.laser.robot_T_sensor);
    std::mt19937_64 rng(5);
    std::normal_distribution<double> gauss;
    const double range_sigma = options.laser.range_sigma_m;
    core::SimulationStep step[2];
    while (simulators[0].Next(&step[0]) && simulators[1].Next(&step[1]) && step[0].time < seconds) {
      for (int r = 0; r < 2; ++r) {
        if (step[r].scan) Add(r, *step[r].scan);
        Add(r, step[r].odometry);
        truth[r] = step[r].true_pose;
      }
      if (!step[1].scan) continue;
      const Eigen::Vector2d z =
          sensor.Predict(step[1].true_pose, step[0].true_pose.translation(), nullptr, nullptr);
      if (z.x() > options.laser.max_range_m || std::abs(z.y()) > 1.5) continue;
      RobotSightings sightings;
      sightings.time = step[1].time;
      sightings.sightings.push_back(
          {sightings.time, 1, 0, z.x() + range_sigma * gauss(rng), z.y() + 0.01 * gauss(rng)});
      Add(1, sightings);
      ++sightings_given;
    }
  }

  template <typename Payload>
  void Add(int r, const Payload& payload) {
    SensorInput input;
    input.stream_id = "robot-" + std::to_string(r);
    input.sequence = streams[r].size() + 1;
    input.payload = payload;
    input.robot_id = r;
    streams[r].push_back(std::move(input));
  }

  core::PipelineOptions options;
  core::TeamSetup team;
  std::vector<SensorInput> streams[2];
  core::Pose2 truth[2];
  int sightings_given = 0;
};

class CountingSink : public OutcomeSink {
 public:
  void OnOutcome(const InputOutcome& outcome) override {
    std::lock_guard<std::mutex> lock(mutex_);
    ++handled_;
    failures_ += !outcome.status.ok();
    if (!outcome.status.ok() && first_failure_.empty()) first_failure_ = outcome.status.message();
  }
  void OnQueueSpace() override {}
  int handled() {
    std::lock_guard<std::mutex> lock(mutex_);
    return handled_;
  }
  int failures() {
    std::lock_guard<std::mutex> lock(mutex_);
    return failures_;
  }
  std::string first_failure() {
    std::lock_guard<std::mutex> lock(mutex_);
    return first_failure_;
  }

 private:
  std::mutex mutex_;
  int handled_ = 0;
  int failures_ = 0;
  std::string first_failure_;
};

std::shared_ptr<Session> MakeTeamSession(const TwoRobotWorld& world) {
  std::shared_ptr<Session> session;
  const core::Status status =
      Session::Create("team", Valid(world.options), {}, {}, &session, {}, nullptr, "",
                      std::make_shared<const core::TeamSetup>(world.team));
  EXPECT_TRUE(status.ok()) << status.message();
  return session;
}

// Every input of both streams: robot 0's all queued before robot 1's first (the collation,
// not the arrival order, puts them in robot-time order), or interleaved in robot-time order.
void Feed(Session* session, const TwoRobotWorld& world, const std::shared_ptr<CountingSink>& sink,
          bool interleaved = false) {
  std::vector<const SensorInput*> order;
  for (const auto& stream : world.streams) {
    for (const SensorInput& input : stream) order.push_back(&input);
  }
  if (interleaved) {
    std::stable_sort(order.begin(), order.end(), [](const SensorInput* a, const SensorInput* b) {
      return std::visit([](const auto& p) { return p.time; }, a->payload) <
             std::visit([](const auto& p) { return p.time; }, b->payload);
    });
  }
  for (const SensorInput* input : order) {
    ASSERT_EQ(session->Enqueue(*input, sink), EnqueueResult::kQueued);
  }
  const int total = static_cast<int>(world.streams[0].size() + world.streams[1].size());
  ASSERT_TRUE(testing::WaitFor([&] { return sink->handled() == total; }, std::chrono::seconds(30)))
      << sink->handled() << " of " << total << " inputs handled";
}

TEST(TeamSessionTest, TwoRobotStreamsAreAppliedInRobotTimeOrderAndEachRobotIsPublished) {
  const TwoRobotWorld world(15.0);
  ASSERT_GT(world.sightings_given, 10);
  const std::shared_ptr<Session> session = MakeTeamSession(world);
  const auto watcher = session->AddWatcher([] {});
  auto sink = std::make_shared<CountingSink>();
  Feed(session.get(), world, sink);

  const SessionStats stats = session->Stats();
  ASSERT_TRUE(stats.team.has_value());
  const core::TeamCounts& counts = stats.team->counts;
  EXPECT_EQ(counts.robot_sightings, world.sightings_given);
  EXPECT_EQ(counts.out_of_time, 0) << "a sighting met a robot away from its time";
  // The gate refuses a true sighting now and then (chi-square tail); nothing else fails.
  EXPECT_EQ(counts.applied + counts.rejected_by_gate, world.sightings_given);
  EXPECT_GE(counts.applied, world.sightings_given * 95 / 100);
  EXPECT_EQ(sink->failures(), counts.rejected_by_gate) << sink->first_failure();
  EXPECT_GT(stats.team->reordered_inputs, 0u);
  EXPECT_EQ(stats.team->held_inputs, 0);
  EXPECT_EQ(stats.applied_messages + stats.rejected_messages,
            world.streams[0].size() + world.streams[1].size());
  int64_t scans = 0;
  for (const auto& stream : world.streams) {
    for (const SensorInput& input : stream) scans += input.payload.index() == 2;
  }
  EXPECT_EQ(stats.counts.scans, scans) << "the team's counts are its robots' together";

  const SessionSummary summary = session->Summary();
  ASSERT_EQ(summary.robots.size(), 2u);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(summary.robots[r].robot_id, r);
    EXPECT_FALSE(summary.robots[r].own_frame);
    EXPECT_LT((summary.robots[r].pose.pose.translation() - world.truth[r].translation()).norm(),
              0.05)
        << "robot " << r;
  }
  // The trajectory holds both robots' poses, each robot's in its own time order.
  const TrajectoryPage page = session->Trajectory(0, 1 << 20);
  double last[2] = {-1.0, -1.0};
  int poses[2] = {0, 0};
  for (const TimedPose& pose : page.poses) {
    ASSERT_TRUE(pose.robot_id == 0 || pose.robot_id == 1);
    EXPECT_GE(pose.robot_time, last[pose.robot_id]);
    last[pose.robot_id] = pose.robot_time;
    ++poses[pose.robot_id];
  }
  EXPECT_GT(poses[0], 100);
  EXPECT_GT(poses[1], 100);
  // The watcher saw both robots move; its snapshot named both.
  bool snapshot_had_both = false, saw_robot[2] = {false, false};
  while (auto update = watcher->TryPop(false)) {
    if (update->snapshot) snapshot_had_both = update->robots.size() == 2;
    saw_robot[update->robot_id] = true;
    for (const RobotState& robot : update->robots) saw_robot[robot.robot_id] = true;
  }
  EXPECT_TRUE(snapshot_had_both);
  EXPECT_TRUE(saw_robot[0] && saw_robot[1]);
  EXPECT_GE(session->Snapshot().estimate.landmarks.size(), 6u) << "one map from both robots";
}

// A team's published map holds its robots' tentative landmarks too, each robot's under ids of
// its own (robots number their candidates alike), as an in-process team fed alike has them.
TEST(TeamSessionTest, EachRobotsTentativeLandmarksArePublishedUnderIdsOfTheirOwn) {
  TwoRobotWorld world(4.0);
  // Posts stay candidates (a candidate lives a few scans at the shipped count of 3).
  world.options.maintenance.promote_after_sightings = 1000;
  const std::shared_ptr<Session> session = MakeTeamSession(world);
  auto sink = std::make_shared<CountingSink>();
  Feed(session.get(), world, sink, /*interleaved=*/true);

  std::unique_ptr<core::TeamPipeline> team;
  ASSERT_TRUE(core::TeamPipeline::Create(world.options, world.team.starts, &team).ok());
  std::vector<const SensorInput*> order;
  for (const auto& stream : world.streams) {
    for (const SensorInput& input : stream) order.push_back(&input);
  }
  std::stable_sort(order.begin(), order.end(), [](const SensorInput* a, const SensorInput* b) {
    return std::visit([](const auto& p) { return p.time; }, a->payload) <
           std::visit([](const auto& p) { return p.time; }, b->payload);
  });
  for (const SensorInput* input : order) {
    const int r = input->robot_id;
    if (const auto* scan = std::get_if<core::LaserScan>(&input->payload)) {
      (void)team->AddScan(r, *scan);
    } else if (const auto* odometry = std::get_if<core::OdometryPose>(&input->payload)) {
      (void)team->AddOdometry(r, *odometry);
    } else if (const auto* sightings = std::get_if<RobotSightings>(&input->payload)) {
      for (core::RobotSighting sighting : sightings->sightings) {
        (void)team->AddRobotSighting(sighting);
      }
    }
  }
  std::map<int64_t, Eigen::Vector2d> expected, published;
  std::set<int64_t> own_ids[2];
  for (int r = 0; r < 2; ++r) {
    for (const core::LandmarkEstimate& landmark : team->robot(r).tentative_landmarks()) {
      expected[landmark.id * core::TeamPipeline::kMaxRobots - r] = landmark.position;
      own_ids[r].insert(landmark.id);
    }
  }
  for (const core::LandmarkEstimate& landmark : session->Snapshot().estimate.landmarks) {
    if (landmark.status == core::LandmarkStatus::kTentative) {
      published[landmark.id] = landmark.position;
    }
  }
  ASSERT_FALSE(own_ids[0].empty());
  ASSERT_FALSE(own_ids[1].empty());
  std::vector<int64_t> shared;
  std::set_intersection(own_ids[0].begin(), own_ids[0].end(), own_ids[1].begin(), own_ids[1].end(),
                        std::back_inserter(shared));
  EXPECT_FALSE(shared.empty()) << "the robots number their candidates alike";
  ASSERT_EQ(published.size(), expected.size());
  for (const auto& [id, position] : expected) {
    ASSERT_TRUE(published.count(id)) << id;
    EXPECT_LT((published[id] - position).norm(), 1e-9) << id;
  }
}

TEST(TeamSessionTest, ATeamSessionSavedAndRestoredGoesOnBitForBit) {
  const TwoRobotWorld world(12.0);
  TwoRobotWorld first_half = world, second_half = world;
  for (int r = 0; r < 2; ++r) {
    const size_t half = world.streams[r].size() / 2;
    first_half.streams[r].resize(half);
    second_half.streams[r].erase(second_half.streams[r].begin(),
                                 second_half.streams[r].begin() + static_cast<ptrdiff_t>(half));
  }
  const std::shared_ptr<Session> original = MakeTeamSession(world);
  auto sink = std::make_shared<CountingSink>();
  Feed(original.get(), first_half, sink, /*interleaved=*/true);
  std::string state;
  ASSERT_TRUE(original->SaveState(&state));

  std::shared_ptr<Session> restored;
  {
    // A session built not started, loaded, then started: what a restart's replay does.
    SessionJournal journal;
    journal.replay = [&](const auto& load, const auto&) { return load(state); };
    ASSERT_TRUE(Session::Create("team", Valid(world.options), {}, {}, &restored, std::move(journal),
                                nullptr, "", std::make_shared<const core::TeamSetup>(world.team))
                    .ok());
  }
  std::string reloaded;
  ASSERT_TRUE(restored->SaveState(&reloaded));
  EXPECT_TRUE(reloaded == state) << "the restored session saves other bytes";
  for (const auto& session : {original, restored}) {
    auto more = std::make_shared<CountingSink>();
    Feed(session.get(), second_half, more, /*interleaved=*/true);
  }
  std::string a, b;
  ASSERT_TRUE(original->SaveState(&a));
  ASSERT_TRUE(restored->SaveState(&b));
  EXPECT_TRUE(a == b) << "the two sessions went apart";
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(original->Summary().robots[r].pose.pose.vector(),
              restored->Summary().robots[r].pose.pose.vector());
  }
}

TEST(TeamSessionTest, AnInputForARobotOutsideTheTeamOrASightingInAOneRobotSessionIsRefused) {
  const TwoRobotWorld world(1.0);
  const std::shared_ptr<Session> session = MakeTeamSession(world);
  auto sink = std::make_shared<CountingSink>();
  SensorInput input = world.streams[0][0];
  input.robot_id = 2;
  ASSERT_EQ(session->Enqueue(input, sink), EnqueueResult::kQueued);
  ASSERT_TRUE(testing::WaitFor([&] { return sink->handled() == 1; }, std::chrono::seconds(10)));
  EXPECT_NE(sink->first_failure().find("robot_id 2: this session estimates 2 robot(s)"),
            std::string::npos)
      << sink->first_failure();

  std::shared_ptr<Session> single;
  ASSERT_TRUE(Session::Create("one", Valid(world.options), world.team.starts[0], {}, &single).ok());
  auto single_sink = std::make_shared<CountingSink>();
  SensorInput sighting;
  sighting.stream_id = "robot";
  sighting.sequence = 1;
  sighting.payload = RobotSightings{0.1, {{0.1, 0, 1, 1.0, 0.0}}};
  ASSERT_EQ(single->Enqueue(sighting, single_sink), EnqueueResult::kQueued);
  ASSERT_TRUE(
      testing::WaitFor([&] { return single_sink->handled() == 1; }, std::chrono::seconds(10)));
  EXPECT_NE(single_sink->first_failure().find("robot sightings need a session of several robots"),
            std::string::npos)
      << single_sink->first_failure();
  EXPECT_FALSE(single->Stats().team.has_value());
}

}  // namespace
}  // namespace rsp::server
