// Team sessions end to end through the real gRPC stack: robots streaming apart into one session,
// each getting its pose back; bad team requests refused; a durable team restored.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "tests/support/child_process.h"
#include "tests/support/team_run.h"
#include "tests/support/test_server.h"

namespace rsp::testing {
namespace {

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
  // The trajectory by robot: every page of robot 1's poses holds all of them and no other's.
  std::vector<pb::TimedPose> all;
  ASSERT_TRUE(server.client()->GetTrajectory("team", &all).ok());
  size_t robot1 = 0;
  for (const auto& timed : all) robot1 += timed.robot_id() == 1;
  size_t filtered = 0;
  for (uint64_t next = 0; next < all.size();) {
    pb::GetTrajectoryRequest request;
    request.set_session_id("team");
    request.set_from_index(next);
    request.set_max_poses(500);
    request.set_robot_id(1);
    grpc::ClientContext context;
    pb::TrajectoryResponse page;
    ASSERT_TRUE(server.stub()->GetTrajectory(&context, request, &page).ok());
    ASSERT_GT(page.next_index(), next);
    for (const auto& timed : page.poses()) EXPECT_EQ(timed.robot_id(), 1u);
    filtered += static_cast<size_t>(page.poses_size());
    next = page.next_index();
  }
  EXPECT_GT(robot1, 100u);
  EXPECT_EQ(filtered, robot1);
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
