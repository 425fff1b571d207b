#include "clients/eval/dataset_run_report.h"

#include <filesystem>
#include <fstream>

#include "clients/map/map_formats.h"
#include "core/common/angle.h"
#include "proto/conversion.h"

namespace rsp::clients {

namespace {

// The poses from robot time `from` on.
Trajectory From(const Trajectory& trajectory, double from) {
  Trajectory out;
  for (const auto& sample : trajectory) {
    if (sample.first >= from) out.push_back(sample);
  }
  return out;
}

}  // namespace

void Score(RunResult* result, std::optional<double> score_from) {
  const Dataset& d = result->dataset;
  const Trajectory scored =
      score_from ? From(result->run.trajectory, *score_from) : result->run.trajectory;
  const Trajectory online = From(result->run.online_trajectory, score_from.value_or(-1e300));
  const bool revised = result->run.stats.trajectory_revisions() > 0 && !online.empty();
  const Trajectory dead_reckoned = From(result->dead_reckoning, score_from.value_or(-1e300));
  if (!d.gps.empty()) {
    const auto glitch = FlagGpsGlitches(d.gps);
    result->gps = ScoreAgainstGps(scored, d.robot_T_reference, d.gps, glitch, kMaxEstimateGapS);
    if (!result->saved_map.empty()) {
      std::vector<TimedPosition> near;
      std::vector<bool> near_glitch;
      for (size_t i = 0; i < d.gps.size(); ++i) {
        for (const auto& landmark : result->saved_map) {
          if ((landmark - d.gps[i].position).norm() <= result->map_reach_m) {
            near.push_back(d.gps[i]);
            near_glitch.push_back(glitch[i]);
            break;
          }
        }
      }
      result->gps_on_map =
          ScoreAgainstGps(scored, d.robot_T_reference, near, near_glitch, kMaxEstimateGapS);
    }
    const auto& localization = result->run.stats.localization();
    if (localization.has_first_lock_time()) {  // Relocalized: the error once locked on.
      result->gps_after_lock =
          ScoreAgainstGps(From(result->run.trajectory, localization.first_lock_time()),
                          d.robot_T_reference, d.gps, glitch, kMaxEstimateGapS);
    }
    result->gps_dead_reckoning = ScoreAgainstGps(result->dead_reckoning, d.robot_T_reference, d.gps,
                                                 glitch, kMaxEstimateGapS);
    result->expected_gps_fixes =
        ScoreAgainstGps(dead_reckoned, d.robot_T_reference, d.gps, glitch, kMaxEstimateGapS)
            .fixes_scored;
    if (revised) {
      result->online_gps =
          ScoreAgainstGps(online, d.robot_T_reference, d.gps, glitch, kMaxEstimateGapS);
    }
  }
  if (!d.truth.empty()) {
    result->truth = ScoreAgainstTruth(scored, d.truth, kMaxEstimateGapS);
    if (revised) result->online_truth = ScoreAgainstTruth(online, d.truth, kMaxEstimateGapS);
    result->expected_truth_samples =
        ScoreAgainstTruth(dead_reckoned, d.truth, kMaxEstimateGapS).samples;
    result->truth_dead_reckoning =
        ScoreAgainstTruth(result->dead_reckoning, d.truth, kMaxEstimateGapS);
  }
  if (!d.landmark_truth.empty()) {
    // Identities are checked on the data (sightings placed with the Vicon poses), not on the
    // estimate: a distorted map must not make up a swap.
    const IdentitySwaps swaps =
        FindSwappedIdentities(SightedLandmarkPositions(d), d.landmark_truth);
    result->landmarks = ScoreLandmarks(result->run.landmarks, d.landmark_truth, swaps);
  }
}

std::string MissingSamples(const RunResult& r) {
  // A revised trajectory (the smoother's) holds its keyframes, further apart than the scoring's
  // gap, and its online one is thinned by the watch rate: neither covers every truth pose by
  // design, so only an estimate that publishes every filter step is checked.
  if (r.run.stats.trajectory_revisions() > 0) return "";
  std::string missing;
  auto check = [&](const char* unit, int scored, int expected) {
    if (scored >= expected) return;
    missing += std::string(missing.empty() ? "" : "; ") + "the estimate scored " +
               std::to_string(scored) + " of " + std::to_string(expected) + " " + unit + " (" +
               std::to_string(expected - scored) + " missing)";
  };
  if (r.truth) check("truth poses", r.truth->samples, r.expected_truth_samples);
  if (r.gps) check("GPS fixes", r.gps->fixes_scored, r.expected_gps_fixes);
  return missing;
}

void AddRunRows(const RunResult& r, const std::string& prefix, std::vector<ReportRow>* rows) {
  auto add = [&](const std::string& key, const std::string& text, bool numeric = true) {
    rows->push_back({prefix + key, text, numeric});
  };
  const auto& stats = r.run.stats;
  int confirmed = 0, tentative = 0;
  for (const auto& landmark : r.run.landmarks) {
    (landmark.status == core::LandmarkStatus::kConfirmed ? confirmed : tentative)++;
  }
  add("session_id", r.run.session_id, false);
  add("initial_pose",
      FormatFixed(r.dataset.initial_pose.x, 3) + " " + FormatFixed(r.dataset.initial_pose.y, 3) +
          " " + FormatFixed(core::RadToDeg(r.dataset.initial_pose.theta), 3) + " deg",
      false);
  add("initial_pose_method", r.dataset.initial_pose_method, false);
  if (!r.dataset.observation_model.empty()) {
    add("observation_model", r.dataset.observation_model, false);
  }
  add("messages", std::to_string(r.run.messages));
  for (const auto& [reason, count] : r.dataset.dropped)
    add("dropped_" + reason, std::to_string(count));
  add("scans", std::to_string(stats.scans()));
  add("observations", std::to_string(stats.observations()));
  add("observations_out_of_range", std::to_string(stats.out_of_range_observations()));
  add("rejected_messages", std::to_string(stats.rejected_messages()));
  add("matched_observations", std::to_string(stats.matched_observations()));
  std::optional<core::CalibrationEstimate> calibration;
  if (stats.has_calibration()) calibration = proto::FromProto(stats.calibration());
  AddHealthRows(proto::FromProto(stats.consistency()), calibration, rows, prefix);
  if (stats.has_pose_particles()) add("pose_particles", std::to_string(stats.pose_particles()));
  add("landmarks_refused_at_cap", std::to_string(stats.landmarks_refused_at_cap()));
  add("landmarks_merged", std::to_string(stats.landmarks_merged()));
  add("landmark_merges_refused", std::to_string(stats.landmark_merges_refused()));
  add("revisits_recognised", std::to_string(stats.revisits_recognised()));
  add("revisits_refused", std::to_string(stats.revisits_refused()));
  add("largest_revisit_correction_m", FormatFixed(stats.largest_revisit_correction_m(), 3));
  if (!r.run.first_rejection.empty()) add("first_rejection", r.run.first_rejection, false);
  add("duration_s", FormatFixed(r.dataset.duration_s, 1));
  add("wall_time_s", FormatFixed(r.run.wall_time_s, 2));
  add("realtime_factor", FormatFixed(r.dataset.duration_s / std::max(1e-9, r.run.wall_time_s), 1));
  add("landmarks", std::to_string(confirmed));
  add("tentative_landmarks", std::to_string(tentative));
  add("trajectory_poses", std::to_string(r.run.trajectory.size()));
  if (r.gps) {
    add("gps_fixes", std::to_string(r.gps->fixes));
    add("gps_fixes_scored", std::to_string(r.gps->fixes_scored));
    add("gps_glitches", std::to_string(r.gps->glitches));
    add("gps_rmse_m", FormatFixed(r.gps->rmse_m, 3));
    add("gps_rmse_without_glitches_m", FormatFixed(r.gps->rmse_without_glitches_m, 3));
    add("gps_mean_error_m", FormatFixed(r.gps->mean_error_m, 3));
    add("gps_max_error_m", FormatFixed(r.gps->max_error_m, 3));
    add("gps_rmse_after_rigid_fit_m", FormatFixed(r.gps->rmse_after_rigid_fit_m, 3));
    add("gps_rigid_fit_rotation_deg",
        FormatFixed(core::RadToDeg(r.gps->rigid_fit_rotation_rad), 2));
    if (r.gps->rmse_start_aligned_m) {
      add("gps_rmse_start_aligned_m", FormatFixed(*r.gps->rmse_start_aligned_m, 3));
      add("gps_start_alignment_deg", FormatFixed(core::RadToDeg(r.gps->start_alignment_rad), 2));
    }
    add("dead_reckoning_gps_rmse_m", FormatFixed(r.gps_dead_reckoning->rmse_without_glitches_m, 3));
    if (r.online_gps) {
      add("online_gps_rmse_without_glitches_m",
          FormatFixed(r.online_gps->rmse_without_glitches_m, 3));
      add("online_gps_max_error_m", FormatFixed(r.online_gps->max_error_m, 3));
    }
  }
  if (r.truth) {
    add("truth_samples", std::to_string(r.truth->samples));
    add("ate_rmse_m", FormatFixed(r.truth->ate_rmse_m, 4));
    add("max_position_error_m", FormatFixed(r.truth->max_error_m, 4));
    add("final_position_error_m", FormatFixed(r.truth->final_error_m, 4));
    // What the estimate itself claims: a final error of metres with a sigma of centimetres is
    // an inconsistency no innovation shows (a map rotated as a whole while nothing was in view).
    const Eigen::Matrix3d& P = r.run.final_pose.covariance;
    add("final_position_sigma_m", FormatFixed(std::sqrt(std::max(0.0, P(0, 0) + P(1, 1))), 4));
    add("final_heading_sigma_deg",
        FormatFixed(core::RadToDeg(std::sqrt(std::max(0.0, P(2, 2)))), 3));
    add("heading_rmse_deg", FormatFixed(r.truth->heading_rmse_deg, 3));
    add("dead_reckoning_ate_rmse_m", FormatFixed(r.truth_dead_reckoning->ate_rmse_m, 4));
    if (r.online_truth) add("online_ate_rmse_m", FormatFixed(r.online_truth->ate_rmse_m, 4));
    if (r.team_aligned_ate_m) add("team_aligned_ate_rmse_m", FormatFixed(*r.team_aligned_ate_m, 4));
  }
  if (r.landmarks) {
    const auto& l = *r.landmarks;
    add("landmarks_scored", std::to_string(l.scored));
    add("landmarks_doubled", std::to_string(l.doubled));
    add("landmarks_unlabelled", std::to_string(l.unlabelled));
    add("landmark_rmse_vicon_m", FormatFixed(l.rmse_m, 4));
    add("landmark_rmse_m", FormatFixed(l.rmse_fitted_m, 4));
    add("landmark_max_error_m", FormatFixed(l.max_fitted_error_m, 4));
    add("landmark_rmse_after_scale_fit_m", FormatFixed(l.rmse_after_scale_fit_m, 4));
    add("landmark_map_scale", FormatFixed(l.map_scale, 4));
    std::string swaps;
    for (const auto& [a, b] : l.swapped_identities) {
      swaps += (swaps.empty() ? "" : " ") + std::to_string(a) + "<->" + std::to_string(b);
    }
    add("landmark_identity_swaps", swaps.empty() ? "none" : swaps, false);
  }
  if (r.gps_on_map) {
    add("gps_fixes_on_map", std::to_string(r.gps_on_map->fixes_scored));
    add("gps_rmse_on_map_without_glitches_m",
        FormatFixed(r.gps_on_map->rmse_without_glitches_m, 3));
    add("gps_max_error_on_map_m", FormatFixed(r.gps_on_map->max_error_m, 3));
  }
  if (stats.has_localization()) {
    const auto& l = stats.localization();
    const double start = r.dataset.messages.front().time();
    add("localization_state", pb::LocalizationState_Name(l.state()), false);
    add("localization_locks", std::to_string(l.locks()));
    add("localization_lost_locks", std::to_string(l.lost_locks()));
    add("localization_off_map_searches", std::to_string(l.off_map_searches()));
    if (l.has_first_lock_time()) {
      add("localization_first_lock_s", FormatFixed(l.first_lock_time() - start, 2));
      add("localization_scans_until_lock", std::to_string(l.scans_until_first_lock()));
    }
    add("localization_last_event", l.last_event(), false);
    if (r.gps_after_lock) {
      add("gps_rmse_after_lock_without_glitches_m",
          FormatFixed(r.gps_after_lock->rmse_without_glitches_m, 3));
      add("gps_max_error_after_lock_m", FormatFixed(r.gps_after_lock->max_error_m, 3));
    }
  }
  for (const auto& stage : stats.stages()) {
    add(stage.stage() + "_mean_ms", FormatFixed(stage.mean_ms(), 4));
  }
  add("bytes_sent", std::to_string(r.run.bytes_sent));
  add("stream_reconnects", std::to_string(r.run.stream_reconnects));
  add("watcher_updates", std::to_string(r.run.watcher_updates));
  add("watcher_reconnects", std::to_string(r.run.watcher_reconnects));
  add("watcher_conflated_updates", std::to_string(r.run.watcher_conflated));
}

namespace {

core::Status WriteTum(const Trajectory& trajectory, const std::string& path) {
  std::ofstream file(path);
  for (const auto& [t, pose] : trajectory) file << TumLine(t, pose.x, pose.y, pose.theta);
  return file ? core::Status::Ok() : core::Status::NotFound("cannot write " + path);
}

}  // namespace

// --tum FILE for each run: FILE itself for one, else FILE with the run's name before the
// extension (robots.tum -> robots_MRCLAM1_robot3.tum).
core::Status WriteTums(const std::string& path, const std::vector<RunResult>& results) {
  for (const auto& r : results) {
    std::string file = path;
    if (results.size() > 1) {
      const std::filesystem::path p(path);
      file = (p.parent_path() / (p.stem().string() + "_" + r.dataset.name + p.extension().string()))
                 .string();
    }
    RSP_RETURN_IF_ERROR(WriteTum(r.run.trajectory, file));
  }
  return core::Status::Ok();
}

core::Status WriteCsvs(const RunResult& r, const std::string& dir, const std::string& name) {
  const std::string base = dir + "/" + name;
  RSP_RETURN_IF_ERROR(WriteTum(r.run.trajectory, base + "_trajectory.tum"));
  {
    std::ofstream file(base + "_trajectory.csv");
    file << "time_s,slam_x,slam_y,slam_theta,ref_x,ref_y\n";
    for (const auto& [t, pose] : r.run.trajectory) {
      const Eigen::Vector2d ref = pose.TransformPoint(r.dataset.robot_T_reference.translation());
      file << FormatFixed(t, 3) << ',' << pose.x << ',' << pose.y << ',' << pose.theta << ','
           << ref.x() << ',' << ref.y() << '\n';
    }
    if (!file) return core::Status::NotFound("cannot write " + base + "_trajectory.csv");
  }
  {
    std::ofstream file(base + "_dead_reckoning.csv");
    file << "time_s,x,y,theta,ref_x,ref_y\n";
    for (size_t i = 0; i < r.dead_reckoning.size(); i += 4) {  // Plenty for a plot.
      const auto& [t, pose] = r.dead_reckoning[i];
      const Eigen::Vector2d ref = pose.TransformPoint(r.dataset.robot_T_reference.translation());
      file << FormatFixed(t, 3) << ',' << pose.x << ',' << pose.y << ',' << pose.theta << ','
           << ref.x() << ',' << ref.y() << '\n';
    }
  }
  {
    std::ofstream file(base + "_map.csv");
    file << "id,known_id,status,x,y,var_x,cov_xy,var_y,sightings\n";
    for (const auto& l : r.run.landmarks) {
      file << l.id << ',' << l.known_id << ','
           << (l.status == core::LandmarkStatus::kConfirmed ? "confirmed" : "tentative") << ','
           << l.position.x() << ',' << l.position.y() << ',' << l.covariance(0, 0) << ','
           << l.covariance(0, 1) << ',' << l.covariance(1, 1) << ',' << l.sightings << '\n';
    }
  }
  {
    // The ground truth, and the error of SLAM and dead reckoning over time.
    std::ofstream truth(base + "_truth.csv"), errors(base + "_errors.csv");
    truth << "time_s,x,y\n";
    errors << "time_s,slam_error_m,dead_reckoning_error_m\n";
    auto row = [&](double t, const Eigen::Vector2d& p) {
      truth << FormatFixed(t, 3) << ',' << p.x() << ',' << p.y() << '\n';
      const auto slam = InterpolatePose(r.run.trajectory, t, kMaxEstimateGapS);
      const auto dr = InterpolatePose(r.dead_reckoning, t, kMaxEstimateGapS);
      if (!slam || !dr) return;
      const Eigen::Vector2d offset = r.dataset.robot_T_reference.translation();
      errors << FormatFixed(t, 3) << ',' << (slam->TransformPoint(offset) - p).norm() << ','
             << (dr->TransformPoint(offset) - p).norm() << '\n';
    };
    for (const auto& fix : r.dataset.gps) row(fix.time, fix.position);
    for (size_t i = 0; i < r.dataset.truth.size(); i += 10) {  // 5 Hz of the 50 Hz Vicon.
      row(r.dataset.truth[i].time, r.dataset.truth[i].pose.translation());
    }
  }
  if (!r.dataset.landmark_truth.empty()) {
    std::ofstream file(base + "_landmark_truth.csv");
    file << "known_id,x,y\n";
    for (const auto& [id, p] : r.dataset.landmark_truth) {
      file << id << ',' << p.x() << ',' << p.y() << '\n';
    }
  }
  return core::Status::Ok();
}

// Ours and the reference's detections, scan by scan, in the sensor frame: what a person looks
// at to see which of ours the reference has not (and which of its we missed).
core::Status WriteDetectionsCsv(const Dataset& dataset,
                                const std::vector<core::ObservationSet>& ours,
                                const ExtractionScore& score, const std::string& path) {
  std::ofstream file(path);
  file << "scan,source,range_m,bearing_rad,diameter_m,matched\n";
  for (size_t scan = 0; scan < ours.size(); ++scan) {
    const auto& set = ours[scan].observations;
    for (size_t i = 0; i < set.size(); ++i) {
      const bool matched = scan < score.matched_ours.size() && score.matched_ours[scan][i];
      file << scan << ",ours," << set[i].range << ',' << set[i].bearing << ',' << set[i].diameter
           << ',' << (matched ? 1 : 0) << '\n';
    }
    if (scan >= dataset.reference_detections.size()) continue;
    for (const auto& z : dataset.reference_detections[scan].observations) {
      file << scan << ",reference," << z.range << ',' << z.bearing << ',' << z.diameter << ",\n";
    }
  }
  if (!file) return core::Status::NotFound("cannot write " + path);
  return core::Status::Ok();
}

}  // namespace rsp::clients
