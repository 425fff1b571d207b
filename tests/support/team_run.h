#ifndef RSP_TESTS_SUPPORT_TEAM_RUN_H_
#define RSP_TESTS_SUPPORT_TEAM_RUN_H_

#include <cmath>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/observation/range_bearing_model.h"
#include "tests/support/team_scenario.h"
#include "tests/support/test_server.h"

// Two simulated robots on Case Study One for team sessions: their messages, starts and truth.
namespace rsp::testing {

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
inline void StreamApart(TestServer* server, const std::string& id, const TeamRun& run,
                        double from_s, double until_s) {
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

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_TEAM_RUN_H_
