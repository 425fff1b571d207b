#include "clients/eval/eval_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <nlohmann/json.hpp>

#include "clients/map/map_formats.h"

namespace rsp::clients {

std::string FormatFixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

std::optional<double> ParseNumber(const std::string& text) {
  try {
    size_t used = 0;
    const double value = std::stod(text, &used);
    if (used == text.size()) return value;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

namespace {

std::string Milliseconds(const core::StageTime& stage) {
  return FormatFixed(stage.mean_s() * 1e3, 4);
}

}  // namespace

void AddHealthRows(const core::ConsistencyReport& consistency,
                   const std::optional<core::CalibrationEstimate>& calibration,
                   std::vector<ReportRow>* rows, const std::string& prefix) {
  const auto add = [&](const std::string& key, const std::string& text, bool numeric = true) {
    rows->push_back({prefix + key, text, numeric});
  };
  add("health_state", core::HealthStateName(consistency.state), false);
  add("health_reason", consistency.reason, false);
  add("health_state_changes", std::to_string(consistency.state_changes));
  add("nis_mean", FormatFixed(consistency.nis_mean, 3));
  add("nis_lower_bound", FormatFixed(consistency.nis_lower, 3));
  add("nis_upper_bound", FormatFixed(consistency.nis_upper, 3));
  add("rejected_share", FormatFixed(consistency.rejected_share, 3));
  add("rejected_sightings", std::to_string(consistency.rejected_sightings));
  add("recoveries", std::to_string(consistency.recoveries));
  add("suspected_doubles", std::to_string(consistency.suspected_doubles));
  add("unseen_share", FormatFixed(consistency.unseen_share, 3));
  add("crowded_pairs", std::to_string(consistency.crowded_pairs));
  if (!calibration) return;
  const char* names[] = {"distance_scale", "turn_scale", "turn_bias", "range_bias_m"};
  const double means[] = {calibration->mean.distance_scale, calibration->mean.turn_scale,
                          calibration->mean.turn_bias, calibration->mean.range_bias};
  for (int k = 0; k < 4; ++k) {
    add(std::string("calibration_") + names[k], FormatFixed(means[k], 4));
    add(std::string("calibration_") + names[k] + "_sigma", FormatFixed(calibration->sigma(k), 4));
  }
}

std::vector<ReportRow> BuildReport(const RunDescription& run,
                                   const core::ExperimentResult& result) {
  const auto& t = result.trajectory;
  const auto& m = result.map;
  const auto& times = result.stage_times;
  const double ratio =
      t.final_error_m > 0.0 ? t.dead_reckoning_final_error_m / t.final_error_m : 0.0;
  int tentative = 0;
  for (const auto& landmark : result.final_estimate.landmarks) {
    tentative += landmark.status == core::LandmarkStatus::kTentative;
  }
  std::vector<ReportRow> rows = {
      {"scenario", run.scenario, false},
      {"algorithm", run.algorithm, false},
      {"seed", std::to_string(run.seed)},
      {"laps", std::to_string(run.laps)},
      {"duration_s", FormatFixed(result.duration_s, 1)},
      {"distance_m", FormatFixed(result.distance_m, 2)},
      {"odometry_samples", std::to_string(result.counts.odometry)},
      {"scans", std::to_string(result.counts.scans)},
      {"samples", std::to_string(result.trajectory.samples)},
      {"laser_range_sigma_m", FormatFixed(run.laser_range_sigma_m, 4)},
      {"laser_max_range_m", FormatFixed(run.laser_max_range_m, 2)},
      {"wheel_sigma_per_sqrt_m", FormatFixed(run.wheel_sigma_per_sqrt_m, 4)},
      {"left_wheel_scale_error", FormatFixed(run.left_wheel_scale_error, 4)},
      {"right_wheel_scale_error", FormatFixed(run.right_wheel_scale_error, 4)},
      {"mean_abs_error_m", FormatFixed(t.mean_abs_error_m, 4)},
      {"std_abs_error_m", FormatFixed(t.std_abs_error_m, 4)},
      {"max_abs_error_m", FormatFixed(t.max_abs_error_m, 4)},
      {"ate_rmse_m", FormatFixed(t.ate_rmse_m, 4)},
      {"final_error_m", FormatFixed(t.final_error_m, 4)},
      {"mean_heading_error_deg", FormatFixed(t.mean_heading_error_deg, 3)},
      {"max_heading_error_deg", FormatFixed(t.max_heading_error_deg, 3)},
      {"dead_reckoning_mean_error_m", FormatFixed(t.dead_reckoning_mean_error_m, 4)},
      {"dead_reckoning_max_error_m", FormatFixed(t.dead_reckoning_max_error_m, 4)},
      {"dead_reckoning_final_error_m", FormatFixed(t.dead_reckoning_final_error_m, 4)},
      {"dead_reckoning_to_slam_final_error_ratio", FormatFixed(ratio, 1)},
      {"true_landmarks", std::to_string(m.true_landmarks)},
      {"landmarks_mapped", std::to_string(m.landmarks_mapped)},
      {"landmarks_matched", std::to_string(m.landmarks_matched)},
      {"missed_landmarks", std::to_string(m.missed_landmarks)},
      {"false_landmarks", std::to_string(m.false_landmarks)},
      {"doubled_landmarks", std::to_string(m.doubled_landmarks)},
      {"tentative_landmarks", std::to_string(tentative)},
      {"landmark_mean_error_m", FormatFixed(m.mean_error_m, 4)},
      {"landmark_max_error_m", FormatFixed(m.max_error_m, 4)},
      {"landmark_rmse_m", FormatFixed(m.rmse_m, 4)},
      {"observations", std::to_string(result.counts.observations)},
      {"matched_observations", std::to_string(result.counts.matched)},
      {"landmarks_promoted", std::to_string(result.maintenance.promoted)},
      {"tentative_dropped", std::to_string(result.maintenance.dropped_tentative)},
      {"landmarks_dropped", std::to_string(result.maintenance.dropped_confirmed)},
      {"landmarks_merged", std::to_string(result.maintenance.merged)},
      {"landmark_merges_refused", std::to_string(result.maintenance.merges_refused)},
      {"extraction_mean_ms", Milliseconds(times.extraction)},
      {"prediction_mean_ms", Milliseconds(times.prediction)},
      {"association_mean_ms", Milliseconds(times.association)},
      {"update_mean_ms", Milliseconds(times.update)},
      {"maintenance_mean_ms", Milliseconds(times.maintenance)},
      {"wall_time_s", FormatFixed(result.wall_time_s, 2)},
  };
  if (!result.smoothed.empty()) {  // The smoother: its final, revised trajectory too.
    const core::TrajectoryAccuracy smoothed = core::EvaluateTrajectory(result.smoothed);
    rows.push_back({"smoothed_ate_rmse_m", FormatFixed(smoothed.ate_rmse_m, 4)});
    rows.push_back({"smoothed_max_abs_error_m", FormatFixed(smoothed.max_abs_error_m, 4)});
  }
  if (result.pose_particles) {
    rows.push_back({"pose_particles", std::to_string(*result.pose_particles)});
  }
  AddHealthRows(result.consistency, result.calibration, &rows);
  return rows;
}

void PrintReport(const std::vector<ReportRow>& rows, std::ostream& out) {
  size_t width = 0;
  for (const auto& row : rows) width = std::max(width, row.key.size());
  for (const auto& row : rows) {
    out << "  " << std::left << std::setw(static_cast<int>(width) + 2) << row.key << row.text
        << "\n";
  }
}

void WriteJson(const std::vector<ReportRow>& rows, std::ostream& out) {
  nlohmann::ordered_json json = nlohmann::ordered_json::object();
  for (const auto& row : rows) {
    if (!row.numeric) {
      json[row.key] = row.text;  // Free text (a server's message, say): the library escapes it.
    } else if (row.text.find_first_not_of("-0123456789") == std::string::npos) {
      json[row.key] = std::stoll(row.text);
    } else if (const auto number = ParseNumber(row.text); number && std::isfinite(*number)) {
      json[row.key] = *number;
    } else {
      json[row.key] = nullptr;  // nan or inf has no JSON number.
    }
  }
  out << json.dump(2) << "\n";
}

void WriteTrajectoryCsv(const core::ExperimentResult& result, std::ostream& out) {
  out << "time_s,est_x,est_y,est_theta,true_x,true_y,true_theta,dr_x,dr_y,dr_theta\n";
  out << std::fixed << std::setprecision(5);
  for (const auto& s : result.samples) {
    out << s.time << ',' << s.estimate.x << ',' << s.estimate.y << ',' << s.estimate.theta << ','
        << s.truth.x << ',' << s.truth.y << ',' << s.truth.theta << ',' << s.dead_reckoning.x << ','
        << s.dead_reckoning.y << ',' << s.dead_reckoning.theta << '\n';
  }
}

void WriteTrajectoryTum(const core::ExperimentResult& result, std::ostream& out) {
  for (const auto& s : result.samples) {
    out << TumLine(s.time, s.estimate.x, s.estimate.y, s.estimate.theta);
  }
}

void WriteMapCsv(const core::ExperimentResult& result, std::ostream& out) {
  out << "id,status,x,y,var_x,cov_xy,var_y,sightings\n";
  out << std::fixed << std::setprecision(5);
  for (const auto& l : result.final_estimate.landmarks) {
    out << l.id << ',' << (l.status == core::LandmarkStatus::kConfirmed ? "confirmed" : "tentative")
        << ',' << l.position.x() << ',' << l.position.y() << ',' << l.covariance(0, 0) << ','
        << l.covariance(0, 1) << ',' << l.covariance(1, 1) << ',' << l.sightings << '\n';
  }
}

}  // namespace rsp::clients
