#include "proto/config_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "proto/config_aliases.h"
#include "proto/config_options.h"

namespace rsp::proto {
namespace {

// Every config file the repository ever shipped (proto/testdata/configs: one copy of each
// distinct version in configs/'s history, named by date and commit) still loads and validates.
TEST(ConfigFileTest, EveryConfigEverShippedStillLoads) {
  const std::filesystem::path folder =
      std::filesystem::path(RSP_SOURCE_DIR) / "proto/testdata/configs";
  int loaded = 0;
  for (const auto& entry : std::filesystem::directory_iterator(folder)) {
    SCOPED_TRACE(entry.path().filename().string());
    pb::SessionConfig config;
    const core::Status read = LoadConfigFile(entry.path().string(), &config);
    ASSERT_TRUE(read.ok()) << read.message();
    core::PipelineOptions options;
    const core::Status valid = FromProto(config, &options);
    EXPECT_TRUE(valid.ok()) << valid.message();
    ++loaded;
  }
  EXPECT_GE(loaded, 24);
}

TEST(ConfigFileTest, TheOldSensorOffsetSpellingIsADeprecatedAlias) {
  pb::SessionConfig old_spelling, new_spelling;
  ASSERT_TRUE(
      ParseConfigText("laser { robot_T_sensor { x: 0.1 y: -0.2 theta: 0.3 } }", &old_spelling)
          .ok());
  ASSERT_TRUE(
      ParseConfigText("laser { robot_t_sensor { x: 0.1 y: -0.2 theta: 0.3 } }", &new_spelling)
          .ok());
  EXPECT_EQ(old_spelling.SerializeAsString(), new_spelling.SerializeAsString());
  EXPECT_DOUBLE_EQ(old_spelling.laser().robot_t_sensor().y(), -0.2);

  std::vector<std::string> notes;
  UpgradeConfigText("laser { robot_T_sensor: { x: 1 } }", &notes);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("write 'robot_t_sensor'"), std::string::npos) << notes[0];
}

TEST(ConfigFileTest, TheFirstConfigsSingleExtractorBecomesACylinderExtractor) {
  pb::SessionConfig config;
  ASSERT_TRUE(ParseConfigText("algorithm: ALGORITHM_EKF\n"
                              "extractor {  # the first configs' shape\n"
                              "  min_diameter_m: 0.03\n  max_diameter_m: 0.3\n}\n"
                              "motion { noise { kappa: 2 } }\n",
                              &config)
                  .ok());
  ASSERT_EQ(config.extractors_size(), 1);
  EXPECT_DOUBLE_EQ(config.extractors(0).cylinders().min_diameter_m(), 0.03);
  EXPECT_DOUBLE_EQ(config.extractors(0).cylinders().max_diameter_m(), 0.3);
  EXPECT_DOUBLE_EQ(config.motion().noise().kappa(), 2.0);
}

TEST(ConfigFileTest, OldSpellingsInJsonToo) {
  pb::SessionConfig config;
  const core::Status parsed = ParseConfigJson(
      R"({"laser": {"robot_T_sensor": {"x": 0.5}}, "extractor": {"minDiameterM": 0.05}})", &config);
  ASSERT_TRUE(parsed.ok()) << parsed.message();
  EXPECT_DOUBLE_EQ(config.laser().robot_t_sensor().x(), 0.5);
  ASSERT_EQ(config.extractors_size(), 1);
  EXPECT_DOUBLE_EQ(config.extractors(0).cylinders().min_diameter_m(), 0.05);
  // The camelCase name never changed.
  ASSERT_TRUE(ParseConfigJson(R"({"laser": {"robotTSensor": {"y": 1}}})", &config).ok());
  EXPECT_DOUBLE_EQ(config.laser().robot_t_sensor().y(), 1.0);
}

TEST(ConfigFileTest, StringsCommentsAndValuesAreNotRewritten) {
  std::vector<std::string> notes;
  const std::string text =
      "# robot_T_sensor in a comment\nalgorithm: robot_T_sensor\n"
      "laser { robot_T_sensor { x: 1 } }\n";
  const std::string upgraded = UpgradeConfigText(text, &notes);
  EXPECT_EQ(upgraded,
            "# robot_T_sensor in a comment\nalgorithm: robot_T_sensor\n"
            "laser { robot_t_sensor { x: 1 } }\n");
  EXPECT_EQ(notes.size(), 1u);
  // A config that uses none of the old spellings is passed through unchanged.
  notes.clear();
  const std::string today = "laser { robot_t_sensor { x: 1 } } extractors { cylinders {} }";
  EXPECT_EQ(UpgradeConfigText(today, &notes), today);
  EXPECT_TRUE(notes.empty());
}

TEST(ConfigFileTest, ShapesTheDocsShowLoad) {
  for (const char* text : {
           "extractors { cylinders {} } extractors { reflectors {} }",
           "particles { pose_particles: 1000 }",
           "smoother { loss: ROBUST_LOSS_CAUCHY loss_scale: 3 }",
           "ekf { observability_constraint_heading_sigma_rad: 0.2 }",
       }) {
    SCOPED_TRACE(text);
    pb::SessionConfig config;
    ASSERT_TRUE(ParseConfigText(text, &config).ok());
    core::PipelineOptions options;
    EXPECT_TRUE(FromProto(config, &options).ok());
  }
}

// A team's file, as rsp-eval --team-config and rsp-player-bridge --team-config read it: text or
// JSON, and an error names the file and where in it.
TEST(ConfigFileTest, ATeamConfigFileLoadsAsTextOrJsonAndAnErrorSaysWhere) {
  const std::string folder = ::testing::TempDir();
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(folder + name) << text;
    return folder + name;
  };
  pb::TeamConfig team;
  ASSERT_TRUE(
      LoadTeamConfigFile(
          write("team.textproto", "robots { unknown_start: true }\nmax_heading_sigma_rad: 0.2"),
          &team)
          .ok());
  EXPECT_EQ(team.robots_size(), 1);
  EXPECT_EQ(team.max_heading_sigma_rad(), 0.2);
  team.Clear();
  ASSERT_TRUE(LoadTeamConfigFile(write("team.json", R"({"mergeMinLandmarks": 5})"), &team).ok());
  EXPECT_EQ(team.merge_min_landmarks(), 5);
  const core::Status bad =
      LoadTeamConfigFile(write("bad.textproto", "max_heading_sigma_rad: 0.2\nno_such: 1"), &team);
  EXPECT_EQ(bad.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("bad.textproto"), std::string::npos) << bad.message();
  EXPECT_NE(bad.message().find("line 2"), std::string::npos) << bad.message();
  EXPECT_EQ(LoadTeamConfigFile(folder + "missing.textproto", &team).code(),
            core::StatusCode::kNotFound);
}

}  // namespace
}  // namespace rsp::proto
