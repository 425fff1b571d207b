#include "clients/eval/eval_command.h"

#include <gtest/gtest.h>

#include <cmath>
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

// --tum: one line per scored estimate, the same poses as --trajectory-csv's.
TEST(EvalCommandTest, WritesTheTrajectoryAsATumFile) {
  const std::string tum_path = ::testing::TempDir() + "/rsp_eval_test.tum";
  const std::string csv_path = ::testing::TempDir() + "/rsp_eval_test.csv";
  std::ostringstream out, err;
  ASSERT_EQ(RunEvalCommand(
                {"--laps", "1", "--seed", "3", "--tum", tum_path, "--trajectory-csv", csv_path},
                out, err),
            0)
      << err.str();
  std::ifstream tum(tum_path), csv(csv_path);
  std::string header;
  std::getline(csv, header);
  int lines = 0;
  for (std::string tum_line, csv_line; std::getline(tum, tum_line);) {
    ASSERT_TRUE(std::getline(csv, csv_line)) << "more TUM lines than CSV rows";
    double t, x, y, z, qx, qy, qz, qw, ct, cx, cy, ctheta;
    ASSERT_EQ(std::sscanf(tum_line.c_str(), "%lf %lf %lf %lf %lf %lf %lf %lf", &t, &x, &y, &z, &qx,
                          &qy, &qz, &qw),
              8);
    ASSERT_EQ(std::sscanf(csv_line.c_str(), "%lf,%lf,%lf,%lf", &ct, &cx, &cy, &ctheta), 4);
    EXPECT_NEAR(t, ct, 1e-5);  // The CSV has five decimals.
    EXPECT_NEAR(x, cx, 1e-5);
    EXPECT_NEAR(y, cy, 1e-5);
    EXPECT_NEAR(std::remainder(2.0 * std::atan2(qz, qw) - ctheta, 2.0 * M_PI), 0.0, 1e-5);
    ++lines;
  }
  EXPECT_GT(lines, 100);
  std::string rest;
  EXPECT_FALSE(std::getline(csv, rest)) << "more CSV rows than TUM lines";
  std::remove(tum_path.c_str());
  std::remove(csv_path.c_str());
}

}  // namespace
}  // namespace rsp::clients
