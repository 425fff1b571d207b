// Team sessions end to end through the real gRPC stack: robots streaming apart into one session,
// each getting its pose back; bad team requests refused; a durable team restored.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "core/observation/range_bearing_model.h"
#include "tests/support/child_process.h"
#include "tests/support/test_server.h"

namespace rsp::testing {
namespace {

// Case Study One's loop from `ahead` metres along its first leg.
core::Scenario Ahead(double ahead) {
  core::Scenario scenario = core::CaseStudyOne();
  const Eigen::Vector2d w0 = scenario.waypoints[0], w1 = scenario.waypoints[1];
  const Eigen::Vector2d first = w0 + ahead * (w1 - w0).normalized();
  scenario.waypoints.push_back(w0);
  scenario.waypoints[0] = first;
  scenario.initial_pose = {first.x(), first.y(), std::atan2((w1 - w0).y(), (w1 - w0).x())};
  return scenario;
}

// Robot 0 0.6 m ahead of robot 1 on the loop; robot 1 sights it at its scans when in range.
struct TeamRun {
  explicit TeamRun(double seconds) {
    const core::Scenario scenarios[2] = {Ahead(0.6), core::CaseStudyOne()};
    options = core::DefaultPipelineOptions(scenarios[0]);
    core::Simulator simulators[2] = {{scenarios[0], {}, 31}, {scenarios[1], {}, 32}};
    const core::RangeBearingModel sensor(options.laser.robot_T_sensor);
    std::mt19937_64 rng(9);
    std::normal_distribution<double> gauss;
    core::SimulationStep step[2];
    for (int r = 0; r < 2; ++r) starts[r] = scenarios[r].initial_pose;
    while (simulators[0].Next(&step[0]) && simulators[1].Next(&step[1]) && step[0].time < seconds) {
      for (int r = 0; r < 2; ++r) {
        if (step[r].scan) Add(r, proto::ToProto(0, *step[r].scan));
        Add(r, proto::ToProto(0, step[r].odometry));
        truth[r] = step[r].true_pose;
      }
      if (!step[1].scan) continue;
      const Eigen::Vector2d z =
          sensor.Predict(step[1].true_pose, step[0].true_pose.translation(), nullptr, nullptr);
      if (z.x() > options.laser.max_range_m || std::abs(z.y()) > 1.5) continue;
      pb::SensorMessage message;
      message.set_time(step[1].time);
      pb::RobotSighting* sighting = message.mutable_robot_sightings()->add_sightings();
      sighting->set_robot_id(0);
      sighting->set_range(z.x() + options.laser.range_sigma_m * gauss(rng));
      sighting->set_bearing(z.y() + 0.01 * gauss(rng));
      Add(1, message);
      ++sightings;
    }
  }

  void Add(int r, pb::SensorMessage message) {
    message.set_robot_id(static_cast<uint32_t>(r));
    messages[r].push_back(std::move(message));
  }

  pb::CreateSessionRequest Request(const std::string& id) const {
    pb::CreateSessionRequest request;
    request.set_session_id(id);
    proto::ToProto(options, request.mutable_config());
    for (const core::Pose2& start : starts) {
      proto::ToProto(start, request.mutable_team()->add_robots()->mutable_initial_pose());
    }
    return request;
  }

  core::PipelineOptions options;
  core::Pose2 starts[2];
  std::vector<pb::SensorMessage> messages[2];
  core::Pose2 truth[2];
  int sightings = 0;
};

// Both robots' messages in [from_s, until_s) of robot time, each robot on its own stream and
// thread, as fast as each goes.
void StreamApart(TestServer* server, const std::string& id, const TeamRun& run, double from_s,
                 double until_s) {
  std::thread robots[2];
  for (int r = 0; r < 2; ++r) {
    robots[r] = std::thread([&, r] {
      SensorStreamer streamer(server->channel(), {id, "robot-" + std::to_string(r)});
      for (const pb::SensorMessage& message : run.messages[r]) {
        if (message.time() >= from_s && message.time() < until_s) {
          ASSERT_TRUE(streamer.Send(message).ok());
        }
      }
      ASSERT_TRUE(streamer.Finish().ok());
    });
  }
  for (auto& robot : robots) robot.join();
}

server::ServerOptions TeamServerOptions() {
  server::ServerOptions options;
  // A loaded machine may stall one robot's thread: the other waits for it, not past it.
  options.team_wait_ms = static_cast<int>(Scaled(std::chrono::seconds(5)).count());
  options.watcher_queue_capacity = 1 << 16;
  return options;
}

TEST(TeamE2eTest, TwoRobotsStreamingApartShareOneMapAndEachGetsItsPoseBack) {
  TestServer server(TeamServerOptions());
  const TeamRun run(15.0);
  ASSERT_GT(run.sightings, 10);
  pb::Session session;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(server.stub()->CreateSession(&context, run.Request("team"), &session).ok());
  }
  EXPECT_EQ(session.team().robots_size(), 2);
  clients::MapWatcher watcher(server.channel(), "team");
  bool saw[2] = {false, false};
  size_t snapshot_robots = 0;
  std::thread watching([&] {
    watcher.Run([&](const pb::Update& update, const clients::WatchedMap&) {
      if (update.snapshot()) snapshot_robots = static_cast<size_t>(update.robots_size());
      if (update.robot_id() < 2) saw[update.robot_id()] = true;
    });
  });
  StreamApart(&server, "team", run, 0.0, 1e9);

  const pb::StatsResponse stats = server.Stats("team");
  const pb::TeamStatus& team = stats.team();
  EXPECT_EQ(team.robot_sightings(), static_cast<uint64_t>(run.sightings));
  EXPECT_EQ(team.sightings_out_of_time(), 0u);
  EXPECT_EQ(team.sightings_applied() + team.sightings_rejected_by_gate(),
            static_cast<uint64_t>(run.sightings));
  EXPECT_GE(team.sightings_applied(), static_cast<uint64_t>(run.sightings) * 95 / 100);
  ASSERT_EQ(team.robots_size(), 2);
  for (uint32_t r = 0; r < 2; ++r) {
    pb::PoseResponse pose;
    ASSERT_TRUE(server.client()->GetPose("team", r, &pose).ok());
    EXPECT_EQ(pose.robot_id(), r);
    EXPECT_FALSE(pose.own_frame());
    const core::Pose2 estimate = proto::FromProto(pose.pose().pose());
    EXPECT_LT((estimate.translation() - run.truth[r].translation()).norm(), 0.05) << "robot " << r;
  }
  pb::PoseResponse pose;
  const grpc::Status unknown = server.client()->GetPose("team", 2, &pose);
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(unknown.error_message().find("estimates 2 robot(s)"), std::string::npos);
  ASSERT_TRUE(server.Delete("team").ok());
  watching.join();
  EXPECT_EQ(snapshot_robots, 2u);
  EXPECT_TRUE(saw[0] && saw[1]);
}

TEST(TeamE2eTest, ATeamRequestThatCannotBeHostedIsRefusedSayingWhy) {
  TestServer server;
  const TeamRun run(1.0);
  auto create = [&](const pb::CreateSessionRequest& request) {
    grpc::ClientContext context;
    pb::Session session;
    return server.stub()->CreateSession(&context, request, &session);
  };
  pb::CreateSessionRequest with_pose = run.Request("a");
  with_pose.mutable_initial_pose()->set_x(1.0);
  grpc::Status status = create(with_pose);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("team.robots"), std::string::npos)
      << status.error_message();

  pb::CreateSessionRequest mpf = run.Request("b");
  mpf.mutable_config()->set_algorithm(pb::ALGORITHM_MPF);
  status = create(mpf);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("EKF only"), std::string::npos) << status.error_message();

  pb::CreateSessionRequest alone = run.Request("c");
  alone.mutable_team()->mutable_robots()->RemoveLast();
  status = create(alone);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("2 to 64 robots"), std::string::npos);

  // A robot sighting streamed into a one-robot session: refused in the ack, named.
  ASSERT_TRUE(server.Create("one").ok());
  SensorStreamer streamer(server.channel(), {"one", "robot"});
  pb::SensorMessage sighting = run.messages[1].back();
  for (const auto& message : run.messages[1]) {
    if (message.has_robot_sightings()) sighting = message;
  }
  sighting.set_robot_id(0);
  ASSERT_TRUE(streamer.Send(sighting).ok());
  ASSERT_TRUE(streamer.Finish().ok());
  ASSERT_EQ(streamer.rejections().size(), 1u);
  EXPECT_NE(streamer.rejections()[0].message().find("need a session of several robots"),
            std::string::npos)
      << streamer.rejections()[0].message();
}

TEST(TeamE2eTest, ADurableTeamSessionIsRestoredWithEveryRobotWhereItWas) {
  ScratchDir scratch("rsp_team_durability_test");
  server::ServerOptions options = TeamServerOptions();
  options.data_dir = scratch.path();
  const TeamRun run(8.0);
  pb::PoseResponse before[2];
  int port = 0;
  {
    TestServer server(options);
    port = server.server()->port();
    grpc::ClientContext context;
    pb::Session session;
    ASSERT_TRUE(server.stub()->CreateSession(&context, run.Request("team"), &session).ok());
    StreamApart(&server, "team", run, 0.0, 4.0);
    for (uint32_t r = 0; r < 2; ++r) {
      ASSERT_TRUE(server.client()->GetPose("team", r, &before[r]).ok());
    }
  }
  TestServer restarted(options, port);
  for (uint32_t r = 0; r < 2; ++r) {
    pb::PoseResponse after;
    ASSERT_TRUE(restarted.client()->GetPose("team", r, &after).ok());
    EXPECT_EQ(after.robot_time(), before[r].robot_time()) << "robot " << r;
    EXPECT_EQ(after.pose().pose().x(), before[r].pose().pose().x());
    EXPECT_EQ(after.pose().pose().theta(), before[r].pose().pose().theta());
  }
  pb::Session session;
  ASSERT_TRUE(restarted.client()->GetSession("team", &session).ok());
  EXPECT_EQ(session.team().robots_size(), 2);
  StreamApart(&restarted, "team", run, 4.0, 1e9);  // Each stream resumes after its last.
  EXPECT_EQ(restarted.Stats("team").team().sightings_out_of_time(), 0u);
}

}  // namespace
}  // namespace rsp::testing
