#ifndef RSP_CLIENTS_EVAL_DATASET_RUN_REPORT_H_
#define RSP_CLIENTS_EVAL_DATASET_RUN_REPORT_H_

#include <optional>
#include <string>
#include <vector>

#include "clients/datasets/dataset.h"
#include "clients/datasets/dataset_scoring.h"
#include "clients/eval/dataset_experiment.h"
#include "clients/eval/eval_report.h"
#include "clients/eval/extraction_score.h"

// One dataset run through a server, scored: its report rows and the files rsp-eval --dataset
// writes of it (CSV, TUM).
namespace rsp::clients {

// One dataset run: what was streamed, what came back, and its scores.
struct RunResult {
  Dataset dataset;
  DatasetRun run;
  Trajectory dead_reckoning;
  std::optional<GpsScore> gps, gps_dead_reckoning, gps_after_lock, gps_on_map;
  // A run from a saved map: its landmarks, and the GPS fixes within the laser's range of one
  // (where localization can see the map; elsewhere it is dead reckoning).
  std::vector<Eigen::Vector2d> saved_map;
  double map_reach_m = 0.0;
  std::optional<TruthScore> truth, truth_dead_reckoning;
  // The online (causal) estimate, where it differs from the final one (a smoother revises).
  std::optional<GpsScore> online_gps;
  std::optional<TruthScore> online_truth;
  std::optional<LandmarkScore> landmarks;
  // A team run's: this robot's ATE after one rigid fit of the whole team (TeamAlignedAte).
  std::optional<double> team_aligned_ate_m;
  // What dead reckoning over the same odometry scores in the scored span: what a complete
  // estimate scores too (MissingSamples).
  int expected_truth_samples = 0;
  int expected_gps_fixes = 0;
  core::Status status;
};

// Scores the run against the dataset's references (GPS, Vicon, landmarks), from robot time
// `score_from` on when given.
void Score(RunResult* result, std::optional<double> score_from);

// What the score did not cover that the run's own input did: the reference samples (truth
// poses, GPS fixes) dead reckoning over the same odometry scores and the estimate does not (a
// gap in the trajectory). Only for an estimate that publishes every filter step (not one the
// smoother revised, whose trajectory holds keyframes). Empty when nothing is missing; else a
// sentence saying how much.
std::string MissingSamples(const RunResult& r);

// The run's rows of the report, each key with `prefix` ("robot3_" when several ran).
void AddRunRows(const RunResult& r, const std::string& prefix, std::vector<ReportRow>* rows);

// --tum FILE for each run: FILE itself for one, else FILE with the run's name before the
// extension (robots.tum -> robots_MRCLAM1_robot3.tum).
core::Status WriteTums(const std::string& path, const std::vector<RunResult>& results);

// The run's trajectory, map and references as CSV files in `dir`, named after `name`.
core::Status WriteCsvs(const RunResult& r, const std::string& dir, const std::string& name);

// Ours and the reference's detections, scan by scan, in the sensor frame: what a person looks
// at to see which of ours the reference has not (and which of its we missed).
core::Status WriteDetectionsCsv(const Dataset& dataset,
                                const std::vector<core::ObservationSet>& ours,
                                const ExtractionScore& score, const std::string& path);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_DATASET_RUN_REPORT_H_
