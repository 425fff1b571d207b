#include "clients/eval/eval_command.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "clients/eval/eval_report.h"

namespace rsp::clients {
namespace {

TEST(EvalReportTest, JsonEscapesFreeTextAndKeepsNumbersNumbers) {
  const std::vector<ReportRow> rows = {{"server_message", "said \"no\"\nat line 2", false},
                                       {"landmarks", "10", true},
                                       {"rmse_m", "0.0123", true},
                                       {"ratio", "nan", true}};
  std::ostringstream out;
  WriteJson(rows, out);
  const nlohmann::json json = nlohmann::json::parse(out.str());
  EXPECT_EQ(json["server_message"], "said \"no\"\nat line 2");
  EXPECT_EQ(json["landmarks"], 10);
  EXPECT_DOUBLE_EQ(json["rmse_m"].get<double>(), 0.0123);
  EXPECT_TRUE(json["ratio"].is_null());
  EXPECT_LT(out.str().find("server_message"), out.str().find("landmarks"));  // Row order kept.
}

TEST(EvalCommandTest, HelpExitsZeroAndNamesTheOptions) {
  std::ostringstream out, err;
  EXPECT_EQ(RunEvalCommand({"--help"}, out, err), 0);
  EXPECT_NE(out.str().find("--scenario"), std::string::npos);
}

TEST(EvalCommandTest, BadCommandLinesExitTwoWithAReason) {
  std::ostringstream out, err;
  EXPECT_EQ(RunEvalCommand({"--bogus"}, out, err), 2);
  EXPECT_NE(err.str().find("--bogus"), std::string::npos);
  EXPECT_EQ(RunEvalCommand({"--scenario", "mars"}, out, err), 2);
  EXPECT_EQ(RunEvalCommand({"--seed", "abc"}, out, err), 2);
  EXPECT_EQ(RunEvalCommand({"--algorithm", "ukf"}, out, err), 2);
  EXPECT_EQ(RunEvalCommand({"--json"}, out, err), 2);
}

TEST(EvalCommandTest, InvalidOptionValuesFailTheRunNamingTheField) {
  std::ostringstream out, err;
  EXPECT_EQ(RunEvalCommand({"--laps", "1", "--range-sigma", "-1"}, out, err), 1);
  EXPECT_NE(err.str().find("laser.range_sigma_m"), std::string::npos);
}

TEST(EvalCommandTest, WritesTheTableAndJsonUnderStableKeys) {
  const std::string json_path = ::testing::TempDir() + "/rsp_eval_test.json";
  std::ostringstream out, err;
  ASSERT_EQ(RunEvalCommand({"--laps", "1", "--seed", "3", "--json", json_path}, out, err), 0)
      << err.str();
  std::ifstream file(json_path);
  std::stringstream json;
  json << file.rdbuf();
  for (const std::string key :
       {"mean_abs_error_m", "max_abs_error_m", "ate_rmse_m", "dead_reckoning_final_error_m",
        "landmarks_mapped", "update_mean_ms"}) {
    EXPECT_NE(json.str().find("\"" + key + "\": "), std::string::npos) << key;
    EXPECT_NE(out.str().find(key), std::string::npos) << key;
  }
  EXPECT_NE(json.str().find("\"scenario\": \"case-study-one\""), std::string::npos);
  std::remove(json_path.c_str());
}

}  // namespace
}  // namespace rsp::clients
