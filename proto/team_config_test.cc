#include "proto/team_config.h"

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include "proto/config_options.h"

namespace rsp::proto {
namespace {

pb::TeamConfig Parse(const std::string& text) {
  pb::TeamConfig config;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &config)) << text;
  return config;
}

TEST(TeamConfigTest, RobotsStartsAndTheTeamsOptionsComeOver) {
  const pb::TeamConfig config = Parse(R"pb(
    robots { initial_pose { x: 1 y: 2 theta: 0.5 } }
    robots {
      initial_pose { x: -1 }
      initial_covariance: [ 0.01, 0, 0, 0, 0.02, 0, 0, 0, 0.003 ]
      unknown_start: true
    }
    sighting_noise { bearing_sigma_rad: 0.03 }
    max_heading_sigma_rad: 0.2
    merge_min_landmarks: 5
    merge_own_map: true
  )pb");
  core::TeamSetup team;
  ASSERT_TRUE(FromProto(config, pb::SessionConfig(), &team).ok());
  ASSERT_EQ(team.starts.size(), 2u);
  EXPECT_EQ(team.starts[0].pose.vector(), Eigen::Vector3d(1, 2, 0.5));
  EXPECT_EQ(team.starts[0].covariance, Eigen::Matrix3d::Identity() * 1e-8);
  EXPECT_EQ(team.starts[1].covariance(1, 1), 0.02);
  EXPECT_EQ(team.options.unknown_starts, std::vector<int>{1});
  ASSERT_TRUE(team.options.sighting_noise.has_value());
  EXPECT_EQ(team.options.sighting_noise->bearing_sigma_rad, 0.03);
  EXPECT_FALSE(team.options.sighting_noise->range_sigma_m.has_value());
  EXPECT_EQ(team.options.max_heading_sigma_rad, 0.2);
  EXPECT_EQ(team.options.merge_min_landmarks, 5);
  EXPECT_TRUE(team.options.merge_own_map);
  const core::TeamOptions defaults;
  EXPECT_EQ(team.options.merge_max_sigma_m, defaults.merge_max_sigma_m);
  EXPECT_TRUE(team.options.robot_options.empty()) << "no robot has a config of its own";

  pb::TeamConfig back;
  ToProto(team, &back);
  core::TeamSetup again;
  ASSERT_TRUE(FromProto(back, pb::SessionConfig(), &again).ok());
  EXPECT_EQ(again.options.unknown_starts, team.options.unknown_starts);
  EXPECT_EQ(again.options.merge_min_landmarks, 5);
  EXPECT_EQ(again.starts[1].pose.vector(), team.starts[1].pose.vector());
  EXPECT_EQ(again.starts[1].covariance, team.starts[1].covariance);
}

TEST(TeamConfigTest, ARobotsConfigIsLaidOverTheSessionsAndItsExtractorsReplaceTheSessions) {
  pb::SessionConfig session;
  ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(
      R"pb(laser { max_range_m: 6 range_sigma_m: 0.02 }
           extractors { cylinders { min_points: 4 } })pb",
      &session));
  const pb::TeamConfig config = Parse(R"pb(
    robots {}
    robots {
      config {
        laser { robot_t_sensor { x: 0.25 } }
        extractors { reflectors {} }
      }
    }
  )pb");
  core::TeamSetup team;
  ASSERT_TRUE(FromProto(config, session, &team).ok());
  ASSERT_EQ(team.options.robot_options.size(), 2u) << "each robot, once one has its own";
  const core::PipelineOptions& first = team.options.robot_options[0];
  const core::PipelineOptions& second = team.options.robot_options[1];
  EXPECT_EQ(first.laser.max_range_m, 6.0);
  EXPECT_EQ(first.laser.robot_T_sensor.x, core::PipelineOptions().laser.robot_T_sensor.x);
  EXPECT_EQ(second.laser.max_range_m, 6.0);
  EXPECT_EQ(second.laser.range_sigma_m, 0.02);
  EXPECT_EQ(second.laser.robot_T_sensor.x, 0.25);
  ASSERT_EQ(second.extractors.size(), 1u);
  EXPECT_TRUE(std::holds_alternative<core::ReflectorExtractorOptions>(second.extractors[0]));
  ASSERT_EQ(first.extractors.size(), 1u);
  EXPECT_EQ(std::get<core::CylinderExtractorOptions>(first.extractors[0]).min_points, 4);
}

TEST(TeamConfigTest, AMalformedTeamIsRefusedNamingTheField) {
  core::TeamSetup team;
  core::Status status = FromProto(Parse(""), pb::SessionConfig(), &team);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("1 to 64 robots, got 0"), std::string::npos) << status.message();

  pb::TeamConfig many;
  for (int r = 0; r < 65; ++r) many.add_robots();
  EXPECT_EQ(FromProto(many, pb::SessionConfig(), &team).code(), core::StatusCode::kInvalidArgument);

  status = FromProto(Parse("robots {} robots { initial_covariance: [ 1, 2 ] }"),
                     pb::SessionConfig(), &team);
  EXPECT_NE(status.message().find("team.robots[1].initial_covariance must have 9 values"),
            std::string::npos)
      << status.message();

  status =
      FromProto(Parse("robots {} robots { initial_pose { x: nan } }"), pb::SessionConfig(), &team);
  EXPECT_NE(status.message().find("team.robots[1].initial_pose must be finite"), std::string::npos)
      << status.message();

  status = FromProto(Parse("robots {} robots { config { laser { max_range_m: -1 } } }"),
                     pb::SessionConfig(), &team);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message().rfind("team.robots[1].config: ", 0), 0u) << status.message();
}

}  // namespace
}  // namespace rsp::proto
