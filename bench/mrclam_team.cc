// MRCLAM's five robots in one team EKF or smoother (issue 34), in process, side by side with
// each robot alone: the shared map, then the shared map with the robots' sightings of each
// other. The shipped config, known landmark identities; every robot starts at its first Vicon
// pose. The smoother's trajectories are scored as revised (as GetTrajectory gives them).
//
//   mrclam_team --data ../shared/datasets/utias_mrclam/MRCLAM_Dataset1
//               [--config configs/mrclam.textproto] [--robots 1,2,3,4,5] [--algorithm smoother]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "clients/datasets/dataset_scoring.h"
#include "clients/datasets/mrclam.h"
#include "core/observation/range_bearing_model.h"
#include "core/pipeline/team_pipeline.h"
#include "proto/config_file.h"
#include "proto/conversion.h"

namespace {

using namespace rsp;

enum class Mode { kAlone, kOneMap, kOneMapWithSightings };

struct TeamRun {
  std::vector<double> ate_m;
  // After one rigid fit of every robot's scored poses together onto Vicon: the team's frame
  // (robot 1's start and its drift before the others merge) taken out, nothing per robot.
  std::vector<double> team_aligned_ate_m;
  clients::LandmarkScore map;  // The team's map (alone: robot 1's).
  core::TeamCounts counts;
  double wall_s = 0.0;
  std::vector<core::TeamMerge> merges;
  // Per merge: the merged pose's error against Vicon after the rigid fit of the team's map at
  // that moment onto the true landmarks (what is left when the map's own offset is taken out).
  std::vector<std::pair<double, double>> merge_errors_in_map;  // (m, rad).
};

// One input of one robot, in the order the robots are fed: by time, every robot's motion
// before any sighting at that time.
struct Event {
  double time = 0.0;
  int kind = 0;  // 0 motion, 1 landmark sightings, 2 a sighting of another robot.
  int robot = 0;
  size_t index = 0;
  bool operator<(const Event& o) const {
    return std::tie(time, kind, robot, index) < std::tie(o.time, o.kind, o.robot, o.index);
  }
};

// MRCLAM robot number (1-5, the reader's name ends in it) -> index in the team.
std::map<int, int> IndexOfRobot(const std::vector<clients::Dataset>& datasets) {
  std::map<int, int> index;
  for (size_t r = 0; r < datasets.size(); ++r) {
    index[datasets[r].name.back() - '0'] = static_cast<int>(r);
  }
  return index;
}

std::pair<double, double> MergeErrorInMap(const std::vector<clients::Dataset>& datasets,
                                          const std::vector<core::LandmarkEstimate>& map,
                                          const core::TeamMerge& merge) {
  const auto swaps = clients::FindSwappedIdentities(clients::SightedLandmarkPositions(datasets[0]),
                                                    datasets[0].landmark_truth);
  std::map<int64_t, Eigen::Vector2d> truth = datasets[0].landmark_truth;
  for (const auto& [a, b] : swaps) std::swap(truth[a], truth[b]);
  std::vector<Eigen::Vector2d> from, to;
  for (const core::LandmarkEstimate& l : map) {
    if (const auto it = truth.find(l.known_id); it != truth.end()) {
      from.push_back(l.position);
      to.push_back(it->second);
    }
  }
  const core::Pose2 fit = from.size() >= 2 ? core::FitRigid2d(from, to) : core::Pose2{};
  const clients::Dataset& d = datasets[merge.robot];
  const size_t k =
      std::min(d.truth.size() - 1, static_cast<size_t>(std::lround(merge.time / 0.02)));
  const core::Pose2 aligned = fit.Compose(merge.pose);
  return {(aligned.translation() - d.truth[k].pose.translation()).norm(),
          std::abs(core::WrapAngle(aligned.theta - d.truth[k].pose.theta))};
}

// A revision replaces each robot's poses from its first time on by its keyframes (robot
// `alone_robot` for a robot alone, whose revisions name robot 0).
void Revise(const core::TrajectoryRevision& revision, int alone_robot,
            std::vector<clients::Trajectory>* estimates) {
  for (size_t r = 0; r < estimates->size(); ++r) {
    if (alone_robot >= 0 && static_cast<int>(r) != alone_robot) continue;
    clients::Trajectory& trajectory = (*estimates)[r];
    trajectory.erase(
        std::lower_bound(trajectory.begin(), trajectory.end(),
                         std::make_pair(revision.from_time, core::Pose2()),
                         [](const auto& a, const auto& b) { return a.first < b.first; }),
        trajectory.end());
  }
  for (const auto& [key, pose] : revision.poses) {
    const int r = alone_robot >= 0 ? alone_robot : key.robot_id;
    if (r < static_cast<int>(estimates->size())) (*estimates)[r].emplace_back(key.time, pose);
  }
}

void TakeRevisions(core::TeamPipeline* team,
                   std::vector<std::unique_ptr<core::SlamPipeline>>* alone,
                   std::vector<clients::Trajectory>* estimates) {
  if (team) {
    if (const auto revision = team->TakeTrajectoryRevision()) Revise(*revision, -1, estimates);
    return;
  }
  for (size_t r = 0; r < alone->size(); ++r) {
    if (const auto revision = (*alone)[r]->TakeTrajectoryRevision()) {
      Revise(*revision, static_cast<int>(r), estimates);
    }
  }
}

bool Run(const std::vector<clients::Dataset>& datasets, const core::PipelineOptions& options,
         const core::TeamOptions& team_options, Mode mode, TeamRun* run) {
  const int robots = static_cast<int>(datasets.size());
  std::vector<core::PoseEstimate> starts;
  for (const auto& d : datasets) starts.push_back({d.initial_pose, Eigen::Matrix3d::Zero()});
  // A robot whose start is unknown maps in its own frame, from the origin.
  for (const int r : team_options.unknown_starts) starts[r] = {};
  std::unique_ptr<core::TeamPipeline> team;
  std::vector<std::unique_ptr<core::SlamPipeline>> alone(robots);
  core::Status status;
  if (mode == Mode::kAlone) {
    for (int r = 0; r < robots && status.ok(); ++r) {
      status = core::SlamPipeline::Create(options, starts[r], &alone[r]);
    }
  } else {
    status = core::TeamPipeline::Create(options, starts, &team, team_options);
  }
  if (!status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return false;
  }

  std::vector<Event> events;
  for (int r = 0; r < robots; ++r) {
    const auto& messages = datasets[r].messages;
    for (size_t i = 0; i < messages.size(); ++i) {
      events.push_back({messages[i].time(), messages[i].has_control() ? 0 : 1, r, i});
    }
    if (mode != Mode::kOneMapWithSightings) continue;
    for (size_t i = 0; i < datasets[r].robot_sightings.size(); ++i) {
      events.push_back({datasets[r].robot_sightings[i].time, 2, r, i});
    }
  }
  std::sort(events.begin(), events.end());
  const std::map<int, int> index_of_robot = IndexOfRobot(datasets);

  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  std::vector<clients::Trajectory> estimates(robots);
  const auto started = std::chrono::steady_clock::now();
  for (const Event& e : events) {
    if (e.kind == 2) {
      const auto& s = datasets[e.robot].robot_sightings[e.index];
      const auto seen = index_of_robot.find(s.robot);
      if (seen == index_of_robot.end()) continue;  // A robot outside this team.
      (void)team->AddRobotSighting({s.time, e.robot, seen->second, s.range, s.bearing});
      continue;
    }
    const auto& message = datasets[e.robot].messages[e.index];
    if (e.kind == 0) {
      const core::ControlInput control{message.time(),
                                       {message.control().u0(), message.control().u1()}};
      (void)(team ? team->AddControl(e.robot, control) : alone[e.robot]->AddControl(control));
    } else {
      core::ObservationSet set;
      if (!proto::FromProto(message.observations(), message.time(), noise, &set).ok()) continue;
      (void)(team ? team->AddObservations(e.robot, set) : alone[e.robot]->AddObservations(set));
    }
    if (team && team->merges().size() > run->merge_errors_in_map.size()) {
      const core::TeamMerge& merge = team->merges()[run->merge_errors_in_map.size()];
      run->merge_errors_in_map.push_back(MergeErrorInMap(datasets, team->landmarks(), merge));
    }
    TakeRevisions(team.get(), &alone, &estimates);
    if (team && !team->merged(e.robot)) continue;  // In a frame of its own: not scored.
    estimates[e.robot].emplace_back(message.time(),
                                    team ? team->pose(e.robot).pose : alone[e.robot]->pose().pose);
  }
  if (team) team->Finish();
  for (auto& pipeline : alone) {
    if (pipeline) pipeline->Finish();
  }
  TakeRevisions(team.get(), &alone, &estimates);
  run->wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  for (int r = 0; r < robots; ++r) {
    run->ate_m.push_back(
        clients::ScoreAgainstTruth(estimates[r], datasets[r].truth, clients::kMaxEstimateGapS)
            .ate_rmse_m);
  }
  std::vector<std::vector<clients::TimedPose>> truths;
  for (const auto& d : datasets) truths.push_back(d.truth);
  run->team_aligned_ate_m = clients::TeamAlignedAte(estimates, truths, clients::kMaxEstimateGapS);
  const auto swaps = clients::FindSwappedIdentities(clients::SightedLandmarkPositions(datasets[0]),
                                                    datasets[0].landmark_truth);
  run->map = clients::ScoreLandmarks(team ? team->landmarks() : alone[0]->confirmed_landmarks(),
                                     datasets[0].landmark_truth, swaps);
  if (team) {
    run->counts = team->counts();
    run->merges = team->merges();
  }
  return true;
}

// The robot sightings against Vicon: each placed from the observer's true pose and compared
// with the seen robot's true position (a check of the data, not of an estimate).
void PrintSightingErrors(const std::vector<clients::Dataset>& datasets,
                         const core::PipelineOptions& options) {
  const std::map<int, int> index_of_robot = IndexOfRobot(datasets);
  std::vector<clients::Trajectory> truths(datasets.size());
  for (size_t r = 0; r < datasets.size(); ++r) {
    for (const auto& t : datasets[r].truth) truths[r].emplace_back(t.time, t.pose);
  }
  const Eigen::Matrix2d noise = options.observation_noise.Covariance(options.laser);
  const core::RangeBearingModel sensor(options.laser.robot_T_sensor);
  std::printf(
      "| observer | sightings scored | median range error | median bearing error | "
      "outside 3 sigma |\n|---|---|---|---|---|\n");
  for (size_t r = 0; r < datasets.size(); ++r) {
    std::vector<double> range_errors, bearing_errors;
    int outside = 0;
    for (const auto& s : datasets[r].robot_sightings) {
      const auto seen = index_of_robot.find(s.robot);
      if (seen == index_of_robot.end()) continue;
      const std::optional<core::Pose2> observer =
          clients::InterpolatePose(truths[r], s.time, clients::kMaxEstimateGapS);
      const std::optional<core::Pose2> observed =
          clients::InterpolatePose(truths[seen->second], s.time, clients::kMaxEstimateGapS);
      if (!observer || !observed) continue;
      const Eigen::Vector2d z =
          sensor.Predict(*observer, observed->translation(), nullptr, nullptr);
      const double dr = s.range - z.x(), db = core::WrapAngle(s.bearing - z.y());
      range_errors.push_back(dr);
      bearing_errors.push_back(db);
      outside += dr * dr / noise(0, 0) > 9.0 || db * db / noise(1, 1) > 9.0;
    }
    auto median = [](std::vector<double> v) {
      if (v.empty()) return 0.0;
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      return v[v.size() / 2];
    };
    std::printf("| %s | %zu | %+.3f m | %+.4f rad | %.1f %% |\n", datasets[r].name.c_str(),
                range_errors.size(), median(range_errors), median(bearing_errors),
                range_errors.empty() ? 0.0 : 100.0 * outside / range_errors.size());
  }
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"MRCLAM robots in one team EKF beside each robot alone (issue 34)"};
  std::string folder, config_file = "configs/mrclam.textproto";
  std::vector<int> robots = {1, 2, 3, 4, 5};
  app.add_option("--data", folder, "an MRCLAM dataset folder")->required();
  app.add_option("--config", config_file, "the session config (the EKF, known association)");
  app.add_option("--robots", robots, "the team's robots, 1 to 5")
      ->delimiter(',')
      ->check(CLI::Range(1, 5));
  double range_sigma = 0.0, bearing_sigma = 0.0;
  app.add_option("--sighting-range-sigma", range_sigma,
                 "robot sightings' range sigma, m (0: the landmark sightings')");
  app.add_option("--sighting-bearing-sigma", bearing_sigma,
                 "robot sightings' bearing sigma, rad (0: the landmark sightings')");
  double min_relative_motion_m = 0.0, max_heading_sigma_rad = 0.0;
  core::TeamOptions merge_defaults;
  double merge_max_sigma_m = merge_defaults.merge_max_sigma_m;
  double merge_max_sigma_rad = merge_defaults.merge_max_sigma_rad;
  app.add_option("--merge-max-sigma-m", merge_max_sigma_m, "TeamOptions.merge_max_sigma_m");
  double merge_link_window_s = merge_defaults.merge_link_window_s;
  app.add_option("--merge-link-window-s", merge_link_window_s, "TeamOptions.merge_link_window_s");
  app.add_option("--merge-max-sigma-rad", merge_max_sigma_rad, "TeamOptions.merge_max_sigma_rad");
  app.add_option("--max-heading-sigma", max_heading_sigma_rad,
                 "TeamOptions.max_heading_sigma_rad (0: no bound)");
  app.add_option("--min-relative-motion-m", min_relative_motion_m,
                 "TeamOptions.min_relative_motion_m (0: every sighting)");
  std::string algorithm = "ekf";
  app.add_option("--algorithm", algorithm, "the team's estimator (the smoother: known starts)")
      ->check(CLI::IsMember({"ekf", "smoother"}));
  CLI11_PARSE(app, argc, argv);
  const bool smoother = algorithm == "smoother";

  core::PipelineOptions options;
  if (const core::Status status = proto::LoadPipelineOptions(config_file, &options); !status.ok()) {
    std::fprintf(stderr, "%s\n", status.message().c_str());
    return 1;
  }
  options.algorithm = smoother ? core::Algorithm::kSmoother : core::Algorithm::kEkf;
  options.association.mode = core::AssociationMode::kKnownId;
  core::TeamOptions team_options;
  team_options.min_relative_motion_m = min_relative_motion_m;
  team_options.max_heading_sigma_rad = max_heading_sigma_rad;
  team_options.merge_max_sigma_m = merge_max_sigma_m;
  team_options.merge_max_sigma_rad = merge_max_sigma_rad;
  team_options.merge_link_window_s = merge_link_window_s;
  if (range_sigma > 0.0 || bearing_sigma > 0.0) {
    team_options.sighting_noise = options.observation_noise;
    if (range_sigma > 0.0) team_options.sighting_noise->range_sigma_m = range_sigma;
    if (bearing_sigma > 0.0) team_options.sighting_noise->bearing_sigma_rad = bearing_sigma;
  }
  std::vector<clients::Dataset> datasets(robots.size());
  double duration_s = 0.0;
  size_t sightings = 0;
  for (size_t r = 0; r < robots.size(); ++r) {
    clients::MrclamOptions reading;
    reading.robot = robots[r];
    if (const core::Status status = clients::ReadMrclam(folder, reading, &datasets[r]);
        !status.ok()) {
      std::fprintf(stderr, "%s\n", status.message().c_str());
      return 1;
    }
    duration_s = std::max(duration_s, datasets[r].duration_s);
    sightings += datasets[r].robot_sightings.size();
  }
  std::printf("%zu robots, %.0f s, %zu sightings of robots\n\n", robots.size(), duration_s,
              sightings);
  PrintSightingErrors(datasets, options);
  std::printf(
      "| run | ATE per robot (m) | landmarks | after similarity fit | sightings applied "
      "/ gated / out of time / repeated / uncertain heading | wall |\n|---|---|---|---|---|---|\n");
  // The last row bounds the sightings' heading sigma by the EKF's own linearisation bound
  // (ekf.observability_constraint_heading_sigma_rad), where the config sets one.
  core::TeamOptions bounded = team_options;
  bounded.max_heading_sigma_rad = options.ekf.observability_constraint_heading_sigma_rad;
  struct Row {
    Mode mode;
    core::TeamOptions team;
    std::string name;
  };
  std::vector<Row> rows = {{Mode::kAlone, team_options, "each robot alone"},
                           {Mode::kOneMap, team_options, "one map"},
                           {Mode::kOneMapWithSightings, team_options, "one map, robot sightings"}};
  if (!smoother && bounded.max_heading_sigma_rad > 0.0 &&
      team_options.max_heading_sigma_rad == 0.0) {
    rows.push_back({Mode::kOneMapWithSightings, bounded,
                    "one map, robot sightings while both heading sigmas < " +
                        std::to_string(bounded.max_heading_sigma_rad).substr(0, 4) + " rad"});
  }
  for (const Row& row : rows) {
    TeamRun run;
    if (!Run(datasets, options, row.team, row.mode, &run)) return 1;
    const char* name = row.name.c_str();
    std::string ate;
    for (const double a : run.ate_m)
      ate += (ate.empty() ? "" : " ") + std::to_string(a).substr(0, 5);
    std::printf(
        "| %s | %s | %d | %.3f m | %lld / %lld / %lld / %lld / %lld | %.1f s (%.0fx real time) "
        "|\n",
        name, ate.c_str(), run.map.mapped, run.map.rmse_after_scale_fit_m,
        static_cast<long long>(run.counts.applied),
        static_cast<long long>(run.counts.rejected_by_gate),
        static_cast<long long>(run.counts.out_of_time), static_cast<long long>(run.counts.repeated),
        static_cast<long long>(run.counts.uncertain_heading), run.wall_s, duration_s / run.wall_s);
  }
  // Robots 2.. with unknown starts: each maps alone until its map is found in the team's. Its
  // poses before then are in its own frame and not scored. A merge is wrong when it puts the
  // robot more than 0.5 m or 5 deg from Vicon; the transform of its own frame is compared with
  // its true start too (its own drift until the merge is in it).
  if (smoother) return 0;  // Unknown starts merge by the EKF only.
  core::TeamOptions unknown = bounded.max_heading_sigma_rad > 0.0 ? bounded : team_options;
  for (size_t r = 1; r < datasets.size(); ++r)
    unknown.unknown_starts.push_back(static_cast<int>(r));
  for (const bool own_map : {false, true}) {
    unknown.merge_own_map = own_map;
    TeamRun run;
    if (!Run(datasets, options, unknown, Mode::kOneMapWithSightings, &run)) return 1;
    std::string ate, aligned;
    for (const double a : run.ate_m) {
      ate += (ate.empty() ? "" : " ") + std::to_string(a).substr(0, 5);
    }
    for (const double a : run.team_aligned_ate_m) {
      aligned += (aligned.empty() ? "" : " ") + std::to_string(a).substr(0, 5);
    }
    std::printf(
        "\nUnknown starts for robots after the first, %s (sightings as in the last "
        "row): ATE after each merge %s m (after one rigid fit of the whole team: %s m), %d "
        "landmarks, map %.3f m; %lld merge searches, %lld refused, %lld too uncertain\n\n",
        own_map ? "own maps fused" : "robots joining at the fitted pose", ate.c_str(),
        aligned.c_str(), run.map.mapped, run.map.rmse_after_scale_fit_m,
        static_cast<long long>(run.counts.merge_searches),
        static_cast<long long>(run.counts.merges_refused),
        static_cast<long long>(run.counts.merges_too_uncertain));
    std::printf(
        "| robot | merged at | evidence | pose error | in the map then | own frame's "
        "error | fit RMS |\n|---|---|---|---|---|---|---|\n");
    int wrong = 0;
    for (size_t m = 0; m < run.merges.size(); ++m) {
      const core::TeamMerge& merge = run.merges[m];
      const clients::Dataset& d = datasets[merge.robot];
      const size_t k =
          std::min(d.truth.size() - 1, static_cast<size_t>(std::lround(merge.time / 0.02)));
      const core::Pose2& at = d.truth[k].pose;
      const double dp = (merge.pose.translation() - at.translation()).norm();
      const double dh = std::abs(core::WrapAngle(merge.pose.theta - at.theta));
      const auto [in_map_m, in_map_rad] = run.merge_errors_in_map[m];
      const double dt = (merge.team_T_own.translation() - d.initial_pose.translation()).norm();
      const double dtheta =
          std::abs(core::WrapAngle(merge.team_T_own.theta - d.initial_pose.theta));
      wrong += in_map_m > 0.5 || in_map_rad > 5.0 * core::kPi / 180.0;
      std::printf(
          "| %s | %.1f s | %s | %.3f m, %.1f deg | %.3f m, %.1f deg | %.3f m, %.1f deg "
          "| %.3f m |\n",
          d.name.c_str(), merge.time, merge.evidence.c_str(), dp, dh * 180.0 / core::kPi, in_map_m,
          in_map_rad * 180.0 / core::kPi, dt, dtheta * 180.0 / core::kPi, merge.rms_residual_m);
    }
    std::printf("\n%zu of %zu robots merged, %d wrong (in the map: more than 0.5 m or 5 deg)\n",
                run.merges.size(), datasets.size() - 1, wrong);
  }
  return 0;
}
