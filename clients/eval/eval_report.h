#ifndef RSP_CLIENTS_EVAL_EVAL_REPORT_H_
#define RSP_CLIENTS_EVAL_EVAL_REPORT_H_

#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "core/eval/experiment.h"

namespace rsp::clients {

// `value` with `decimals` digits after the point, as every figure of a report is printed.
std::string FormatFixed(double value, int decimals);

// The whole of `text` as a number (a command-line value), or nothing.
std::optional<double> ParseNumber(const std::string& text);

// One figure of the report under a stable key (the JSON key), with its printed text.
struct ReportRow {
  std::string key;
  std::string text;
  bool numeric = true;
};

// What was run, for the report's header rows.
struct RunDescription {
  std::string scenario;
  std::string algorithm;
  uint64_t seed = 0;
  int laps = 0;
  double laser_range_sigma_m = 0.0;
  double laser_max_range_m = 0.0;
  double wheel_sigma_per_sqrt_m = 0.0;
  double left_wheel_scale_error = 0.0;
  double right_wheel_scale_error = 0.0;
};

// The estimate's health (consistency monitor) and calibration, beside the error rows:
// health_state, health_reason, nis_mean, ..., calibration_turn_scale, ...
void AddHealthRows(const core::ConsistencyReport& consistency,
                   const std::optional<core::CalibrationEstimate>& calibration,
                   std::vector<ReportRow>* rows, const std::string& prefix = "");

std::vector<ReportRow> BuildReport(const RunDescription& run, const core::ExperimentResult& result);

// The table a person reads: key, value, aligned.
void PrintReport(const std::vector<ReportRow>& rows, std::ostream& out);

// A flat JSON object of every row (numbers unquoted).
void WriteJson(const std::vector<ReportRow>& rows, std::ostream& out);

// time, estimate, truth and dead-reckoning poses per sample.
void WriteTrajectoryCsv(const core::ExperimentResult& result, std::ostream& out);
// The estimate per scan as a TUM trajectory (clients/map/map_formats.h's TumLine).
void WriteTrajectoryTum(const core::ExperimentResult& result, std::ostream& out);

// id, status, position and covariance of every landmark of the final map.
void WriteMapCsv(const core::ExperimentResult& result, std::ostream& out);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_EVAL_REPORT_H_
