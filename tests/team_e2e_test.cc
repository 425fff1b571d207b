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
  EXPECT_NE(status.error_message().find("EKF or the smoother only"), std::string::npos)
      << status.error_message();

  pb::CreateSessionRequest none = run.Request("c");
  none.mutable_team()->clear_robots();
  none.mutable_team()->set_min_relative_motion_m(1.0);  // A team with options and no robot.
  status = create(none);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("1 to 64 robots"), std::string::npos);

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

void ExpectADurableTeamSessionIsRestoredWithEveryRobotWhereItWas(pb::Algorithm algorithm) {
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
    pb::CreateSessionRequest request = run.Request("team");
    request.mutable_config()->set_algorithm(algorithm);
    ASSERT_TRUE(server.stub()->CreateSession(&context, request, &session).ok());
    EXPECT_EQ(session.config().algorithm(), algorithm);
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

TEST(TeamE2eTest, ADurableTeamSessionIsRestoredWithEveryRobotWhereItWas) {
  ExpectADurableTeamSessionIsRestoredWithEveryRobotWhereItWas(pb::ALGORITHM_EKF);
}

// The team smoother's graph of keyframe chains, restored to the bit.
TEST(TeamE2eTest, ADurableSmootherTeamSessionIsRestoredWithEveryRobotWhereItWas) {
  ExpectADurableTeamSessionIsRestoredWithEveryRobotWhereItWas(pb::ALGORITHM_SMOOTHER);
}

// A team session created with robot 0 alone; robot 1 joins it later on a stream of its own
// (SensorMessage.join_team first), is estimated, and is restored with it from the data
// directory. Joins the session cannot take are refused in the ack, saying why.
TEST(TeamE2eTest, ARobotJoinsARunningTeamAndIsRestoredWithIt) {
  ScratchDir scratch("rsp_team_join_test");
  server::ServerOptions options = TeamServerOptions();
  options.data_dir = scratch.path();
  options.snapshot_records = 200;  // Snapshots after the join: the restore loads one.
  const TeamRun run(8.0);
  pb::CreateSessionRequest request = run.Request("team");
  request.mutable_team()->mutable_robots()->RemoveLast();  // Robot 0 only, at creation,
  request.mutable_team()->set_max_robots(2);               // and room for one more.
  auto join = [&](uint32_t robot) {
    pb::SensorMessage message;
    message.set_robot_id(robot);
    message.set_time(0.0);
    proto::ToProto(run.starts[1], message.mutable_join_team()->mutable_initial_pose());
    return message;
  };
  pb::PoseResponse before;
  int port = 0;
  {
    TestServer server(options);
    port = server.server()->port();
    grpc::ClientContext context;
    pb::Session session;
    ASSERT_TRUE(server.stub()->CreateSession(&context, request, &session).ok());
    {
      SensorStreamer robot0(server.channel(), {"team", "robot-0"});
      for (const pb::SensorMessage& message : run.messages[0]) {
        ASSERT_TRUE(robot0.Send(message).ok());
      }
      ASSERT_TRUE(robot0.Finish().ok());
    }
    pb::PoseResponse pose;
    EXPECT_EQ(server.client()->GetPose("team", 1, &pose).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);  // Not in the team yet.
    {
      SensorStreamer robot1(server.channel(), {"team", "robot-1"});
      ASSERT_TRUE(robot1.Send(join(1)).ok());
      for (const pb::SensorMessage& message : run.messages[1]) {
        ASSERT_TRUE(robot1.Send(message).ok());
      }
      ASSERT_TRUE(robot1.Finish().ok());
      for (const pb::Rejection& rejection : robot1.rejections()) {
        // Only its sightings of robot 0, whose estimate is 8 s ahead by now.
        EXPECT_NE(rejection.message().find("sighting"), std::string::npos) << rejection.message();
      }
    }
    const pb::StatsResponse stats = server.Stats("team");
    ASSERT_EQ(stats.team().robots_size(), 2);
    ASSERT_TRUE(server.client()->GetPose("team", 1, &before).ok());
    EXPECT_LT(std::hypot(before.pose().pose().x() - run.truth[1].x,
                         before.pose().pose().y() - run.truth[1].y),
              0.05);
    EXPECT_GT(before.robot_time(), 7.9);

    // Joins that cannot be taken, each named in the ack; the team stays as it is.
    SensorStreamer others(server.channel(), {"team", "others"});
    pb::SensorMessage again = join(1), beyond = join(5), own_config = join(2), no_room = join(2);
    own_config.mutable_join_team()->mutable_config()->mutable_laser()->set_max_range_m(2.0);
    for (pb::SensorMessage message : {again, beyond, own_config, no_room}) {
      ASSERT_TRUE(others.Send(message).ok());
    }
    ASSERT_TRUE(others.Finish().ok());
    const auto rejections = others.rejections();
    ASSERT_EQ(rejections.size(), 4u);
    EXPECT_EQ(rejections[0].code(), grpc::StatusCode::ALREADY_EXISTS);
    EXPECT_NE(rejections[0].message().find("robot 1 is in the team already"), std::string::npos)
        << rejections[0].message();
    EXPECT_EQ(rejections[1].code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(rejections[1].message().find("the next robot's id is 2"), std::string::npos)
        << rejections[1].message();
    EXPECT_EQ(rejections[2].code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(rejections[2].message().find("join_team.config"), std::string::npos)
        << rejections[2].message();
    EXPECT_EQ(rejections[3].code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(rejections[3].message().find("made for 2 robot(s)"), std::string::npos)
        << rejections[3].message();
    EXPECT_EQ(server.Stats("team").team().robots_size(), 2);

    ASSERT_TRUE(server.Create("one").ok());
    SensorStreamer single(server.channel(), {"one", "s"});
    ASSERT_TRUE(single.Send(join(1)).ok());
    ASSERT_TRUE(single.Finish().ok());
    ASSERT_EQ(single.rejections().size(), 1u);
    EXPECT_NE(single.rejections()[0].message().find("robots join a team session"),
              std::string::npos)
        << single.rejections()[0].message();
  }
  TestServer restarted(options, port);
  // From a snapshot holding the joined robot (one that failed to load would mean a replay of
  // the whole journal, some 1,900 records).
  EXPECT_LT(restarted.server()->restored().records, 200u);
  EXPECT_TRUE(restarted.server()->restored().problems.empty());
  pb::PoseResponse after;
  ASSERT_TRUE(restarted.client()->GetPose("team", 1, &after).ok());
  EXPECT_EQ(after.robot_time(), before.robot_time());
  EXPECT_EQ(after.pose().pose().x(), before.pose().pose().x());
  EXPECT_EQ(after.pose().pose().theta(), before.pose().pose().theta());
  EXPECT_EQ(restarted.Stats("team").team().robots_size(), 2);
}

}  // namespace
}  // namespace rsp::testing
