#include "clients/eval/dataset_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

#include "clients/datasets/mrclam.h"
#include "clients/datasets/simulated_team.h"
#include "clients/datasets/victoria_park.h"
#include "clients/eval/dataset_experiment.h"
#include "clients/eval/dataset_run_report.h"
#include "clients/eval/eval_report.h"
#include "clients/eval/extraction_score.h"
#include "clients/lib/channel_security.h"
#include "clients/lib/link_emulator.h"
#include "clients/lib/local_server.h"
#include "clients/lib/rsp_client.h"
#include "clients/map/map_formats.h"
#include "common/command_line.h"
#include "core/common/angle.h"
#include "core/eval/experiment.h"
#include "core/motion/motion_model.h"
#include "proto/config_file.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/map_file.h"

namespace rsp::clients {
namespace {

// Everything rsp-eval --dataset's command line says.
struct DatasetFlags {
  ChannelSecurity security;  // How --server is reached.
  std::string dataset, data, algorithm, config, robot = "all", association = "known", server, link,
                                                json, out_dir, range_model = "depth", tum;
  std::string server_binary;  // The local server's program when no --server is given.
  std::optional<int> max_scans, particles;
  std::optional<double> max_time_s, range_offset_m, command_delay_s, from_time_s, until_time_s,
      score_from_time_s;
  std::string map, mode = "localization", save_map;
  bool relocalize = false;
  std::optional<uint64_t> filter_seed;
  bool plot = false, quiet = false, keep_session = false;
  int batch_ms = 100;  // The streamers' batch span.
  // mrclam --robot all --team: one session for the five robots (CreateSessionRequest.team).
  bool team = false, no_sightings = false;
  std::vector<int> unknown_starts;  // Robot numbers (2-5) whose start the team is not told.
  std::string team_config;          // A TeamConfig in protobuf text.
  SimulatedTeamOptions simulated;   // --dataset simulated: the scenario, robots, seed and laps.
  bool mrclam() const { return dataset == "mrclam"; }
  bool simulated_team() const { return dataset == "simulated"; }
  // The runs whose robots see each other (MRCLAM's five, a simulated team).
  bool several_robots() const { return (mrclam() && robot == "all") || simulated_team(); }
};

void AddDatasetOptions(CLI::App* app, DatasetFlags* f) {
  app->add_option("--dataset", f->dataset,
                  "victoria-park (ACFR tree detections, all 7249 scans), victoria-park-raw (raw "
                  "laser scans 0-1999, the server extracts trees), mrclam (UTIAS MRCLAM; --data "
                  "is an MRCLAM_DatasetN folder), simulated (a team of simulated robots on one "
                  "loop: --scenario, --robots; no --data)")
      ->required()
      ->check(CLI::IsMember({"victoria-park", "victoria-park-raw", "mrclam", "simulated"}));
  app->add_option("--data", f->data,
                  "the dataset's folder, e.g. ../shared/datasets/victoria_park (not for "
                  "simulated)");
  app->add_option("--scenario", f->simulated.scenario,
                  "simulated: the loop the robots drive (case-study-one, case-study-one-walls, "
                  "loop-4x4)")
      ->capture_default_str();
  app->add_option("--robots", f->simulated.robots,
                  "simulated: how many robots, spread evenly along the loop, each seeing the "
                  "others within its laser's physical range")
      ->check(CLI::Range(1, SimulatedTeamOptions::kMaxRobots))
      ->capture_default_str();
  app->add_option("--seed", f->simulated.seed, "simulated: robot r's simulator seed is SEED + r")
      ->capture_default_str();
  app->add_option("--laps", f->simulated.laps,
                  "simulated: laps of the loop (default: the "
                  "scenario's)")
      ->check(CLI::Range(1, 1000));
  app->add_option("--algorithm", f->algorithm,
                  "ekf, mpf, fastslam2 or smoother (default: the config's)")
      ->check(CLI::IsMember({"ekf", "mpf", "fastslam2", "smoother"}));
  app->add_option("--config", f->config,
                  "session config (text or .json; default: the built-in copy of "
                  "configs/victoria_park.textproto or configs/mrclam.textproto)");
  app->add_option("--robot", f->robot, "mrclam: which robot, 1 to 5, or all (five concurrent)")
      ->check(CLI::IsMember({"1", "2", "3", "4", "5", "all"}))
      ->capture_default_str();
  app->add_option("--association", f->association,
                  "mrclam: known (barcodes), unknown (nearest neighbour) or joint (unknown, "
                  "joint compatibility)")
      ->check(CLI::IsMember({"known", "unknown", "joint"}))
      ->capture_default_str();
  app->add_option("--max-scans", f->max_scans,
                  "victoria-park: only the first N scans (and their odometry)");
  app->add_option("--max-time", f->max_time_s, "mrclam: only the first S seconds");
  app->add_option("--range-model", f->range_model,
                  "mrclam: depth (the camera's range is depth along its axis, range = depth / "
                  "cos(bearing)) or raw (as recorded)")
      ->check(CLI::IsMember({"depth", "raw"}))
      ->capture_default_str();
  app->add_option("--range-offset", f->range_offset_m,
                  "mrclam: metres subtracted from every range (default 0: the config's "
                  "calibration.range_bias estimates the offset online)");
  app->add_option("--command-delay", f->command_delay_s,
                  "mrclam: seconds after its time stamp that a robot acts on a command");
  app->add_option("--particles", f->particles, "mpf / fastslam2: pose particles");
  app->add_option("--filter-seed", f->filter_seed, "mpf / fastslam2: the filter's seed");
  app->add_option("--server", f->server,
                  "use this rsp-server (default: a local rsp-server process on a loopback port)")
      ->check(common::kHostPort);
  app->add_option("--server-binary", f->server_binary,
                  "without --server: the rsp-server program to start (default: the one beside "
                  "rsp-eval, else on PATH)")
      ->check(CLI::ExistingFile);
  AddChannelSecurityFlags(app, &f->security);
  app->add_option("--batch-ms", f->batch_ms,
                  "each robot's batch span in ms (0: every input in a message of its own)")
      ->check(CLI::Range(0, static_cast<int>(kMaxBatchMs.count())))
      ->capture_default_str();
  app->add_option("--link", f->link,
                  "through an emulated wireless link, e.g. "
                  "delay_ms=50,jitter_ms=20,kbps=1000,cut_every_s=30,cut_s=2");
  app->add_option("--json", f->json, "every figure as a flat JSON object");
  app->add_option("--tum", f->tum,
                  "the final trajectory as a TUM file (time x y z qx qy qz qw); with several "
                  "runs (mrclam --robot all) FILE gets each run's name before its extension");
  app->add_option("--out-dir", f->out_dir,
                  "CSV of trajectories, maps and errors (and PNG plots, see --plot)");
  app->add_flag("--plot", f->plot,
                "with --out-dir: draw PNG plots with scripts/plot_dataset.py (Debian's "
                "python3-matplotlib)");
  app->add_flag("--quiet", f->quiet, "no progress lines");
  app->add_option("--from-time", f->from_time_s,
                  "only messages from S seconds after the first on (with --map: the slice "
                  "starts where the saved map's run stopped, at its saved pose)");
  app->add_option("--until-time", f->until_time_s,
                  "only messages before S seconds after the first");
  app->add_option("--score-from-time", f->score_from_time_s,
                  "score the trajectory from S seconds after the first message on");
  app->add_option("--save-map", f->save_map, "export the session's final map to this file");
  app->add_flag("--keep-session", f->keep_session,
                "leave the session on the server afterwards (to look at it with rsp-web)");
  app->add_option("--map", f->map, "start the session from this map file (see --mode)");
  app->add_option("--mode", f->mode, "with --map: localization or continue")
      ->check(CLI::IsMember({"localization", "continue"}))
      ->capture_default_str();
  app->add_flag("--relocalize", f->relocalize,
                "with --mode localization: no start pose; the session finds it on the map");
  app->add_flag("--team", f->team,
                "mrclam --robot all, or simulated: every robot in one session, one map (the EKF), "
                "each on a stream of its own, with their sightings of each other");
  app->add_flag("--no-sightings", f->no_sightings,
                "with --team: leave the robots' sightings of each other out");
  app->add_option(
         "--unknown-starts", f->unknown_starts,
         "with --team: robots (2 or higher) whose start the session is not told; each maps "
         "in a frame of its own until its map is found in the team's, and is scored "
         "from its merge on")
      ->delimiter(',')
      ->check(CLI::Range(2, SimulatedTeamOptions::kMaxRobots));
  app->add_option("--team-config", f->team_config,
                  "with --team: the team's options, a TeamConfig in protobuf text (robots' "
                  "starts come from the data)")
      ->check(CLI::ExistingFile);
}

// --team's TeamConfig: the file's options, the unknown starts of the command line.
core::Status LoadTeamConfig(const DatasetFlags& flags, int robots, pb::TeamConfig* team) {
  if (!flags.team_config.empty()) {
    RSP_RETURN_IF_ERROR(proto::LoadTeamConfigFile(flags.team_config, team));
    if (team->robots_size() > 0) {
      return core::Status::InvalidArgument(flags.team_config +
                                           ": the robots come from the data; give options only");
    }
  }
  for (int robot = 1; robot <= robots; ++robot) {
    pb::TeamRobot* added = team->add_robots();
    for (const int unknown : flags.unknown_starts) {
      if (unknown == robot) added->set_unknown_start(true);
    }
  }
  return core::Status::Ok();
}

// --team: the five robots in one session; each robot with an unknown start scored from its
// merge on (before it, its poses are in a frame of its own).
core::Status RunTeamAndScore(const DatasetFlags& flags, const std::string& address,
                             const pb::SessionConfig& config, std::vector<RunResult>* results,
                             std::ostream& err) {
  pb::TeamConfig team;
  RSP_RETURN_IF_ERROR(LoadTeamConfig(flags, static_cast<int>(results->size()), &team));
  std::vector<const Dataset*> robots;
  std::map<int, int> team_index;
  for (size_t r = 0; r < results->size(); ++r) {
    robots.push_back(&(*results)[r].dataset);
    team_index[static_cast<int>(r) + 1] = static_cast<int>(r);  // Robot r + 1 of the data.
  }
  DatasetRunOptions run_options;
  run_options.server = address;
  run_options.config = config;
  run_options.keep_session = flags.keep_session;
  run_options.batch_ms = std::chrono::milliseconds(flags.batch_ms);
  const double start = robots[0]->messages.front().time();
  double duration = 0.0;
  for (const Dataset* robot : robots) duration = std::max(duration, robot->duration_s);
  if (!flags.quiet) {
    run_options.on_progress = [&](double t) {
      err << "rsp-eval: team " << FormatFixed(100.0 * (t - start) / duration, 0) << "% ("
          << FormatFixed(t - start, 0) << " of " << FormatFixed(duration, 0) << " s)\n";
    };
  }
  std::vector<DatasetRun> runs;
  int64_t left = 0;
  RSP_RETURN_IF_ERROR(RunTeamThroughServer(robots, team_index, run_options, team,
                                           !flags.no_sightings, &runs, &left));
  std::string never_merged;
  std::vector<Trajectory> scored(results->size());
  std::vector<std::vector<TimedPose>> truths(results->size());
  for (size_t r = 0; r < results->size(); ++r) {
    RunResult& result = (*results)[r];
    result.run = std::move(runs[r]);
    std::optional<double> from;
    if (flags.score_from_time_s)
      from = result.dataset.messages.front().time() + *flags.score_from_time_s;
    if (team.robots(static_cast<int>(r)).unknown_start()) {
      const auto& merges = result.run.stats.team().merges();
      const auto merge =
          std::find_if(merges.begin(), merges.end(),
                       [&](const pb::TeamMergeEvent& m) { return m.robot_id() == r; });
      if (merge == merges.end()) {
        never_merged += " " + result.dataset.name;
        continue;
      }
      from = std::max(from.value_or(-1e300), merge->robot_time());
    }
    Score(&result, from);
    for (const auto& pose : result.run.trajectory) {
      if (!from || pose.first >= *from) scored[r].push_back(pose);
    }
    truths[r] = result.dataset.truth;
  }
  const std::vector<double> aligned = TeamAlignedAte(scored, truths, kMaxEstimateGapS);
  for (size_t r = 0; r < results->size(); ++r) {
    if (!truths[r].empty()) (*results)[r].team_aligned_ate_m = aligned[r];
  }
  if (!never_merged.empty()) {
    return core::Status::FailedPrecondition("never merged into the team's frame, so not scored:" +
                                            never_merged);
  }
  return core::Status::Ok();
}

// The session config: the file or the built-in copy of the shipped one, with the command
// line's overrides applied through the options (the config's one conversion).
core::Status LoadSessionConfig(const DatasetFlags& flags, pb::SessionConfig* config,
                               core::PipelineOptions* options) {
  if (flags.simulated_team() && flags.config.empty()) {
    // The simulation's own models, as rsp-eval --scenario runs them.
    const std::optional<core::Scenario> scenario =
        core::ScenarioByName(flags.simulated.scenario, flags.simulated.seed);
    if (!scenario) {
      return core::Status::InvalidArgument("no scenario named '" + flags.simulated.scenario + "'");
    }
    proto::ToProto(core::DefaultPipelineOptions(*scenario), config);
  } else {
    RSP_RETURN_IF_ERROR(
        flags.config.empty()
            ? proto::ParseConfigText(EmbeddedConfig(flags.mrclam() ? "mrclam" : "victoria_park"),
                                     config)
            : proto::LoadConfigFile(flags.config, config));
  }
  RSP_RETURN_IF_ERROR(proto::FromProto(*config, options));
  if (!flags.algorithm.empty()) options->algorithm = *core::ParseAlgorithm(flags.algorithm);
  if (flags.particles) options->particles.pose_particles = *flags.particles;
  if (flags.filter_seed) options->particles.seed = *flags.filter_seed;
  if (flags.mrclam() && flags.association != "known") {
    options->association.mode = flags.association == "joint"
                                    ? core::AssociationMode::kJointCompatibility
                                    : core::AssociationMode::kNearestNeighbour;
  }
  RSP_RETURN_IF_ERROR(options->Validate());
  proto::ToProto(*options, config);
  return core::Status::Ok();
}

// The datasets to run: one, or MRCLAM's robots side by side; with their dead reckoning.
core::Status ReadDatasets(const DatasetFlags& flags, const core::PipelineOptions& options,
                          std::vector<RunResult>* results) {
  if (flags.simulated_team()) {
    if (!flags.data.empty()) {
      return core::Status::InvalidArgument("--dataset simulated reads no --data");
    }
    std::vector<Dataset> robots;
    RSP_RETURN_IF_ERROR(SimulateTeam(flags.simulated, options, &robots));
    results->assign(robots.size(), RunResult());
    for (size_t r = 0; r < robots.size(); ++r) {
      RunResult& result = (*results)[r];
      result.dataset = std::move(robots[r]);
      result.dead_reckoning = DeadReckon(result.dataset.messages, result.dataset.initial_pose,
                                         *core::MakeMotionModel(options.motion));
    }
    return core::Status::Ok();
  }
  if (flags.data.empty()) return core::Status::InvalidArgument("--dataset needs --data FOLDER");
  std::vector<int> robots = {0};
  if (flags.mrclam()) {
    robots = flags.robot == "all" ? std::vector<int>{1, 2, 3, 4, 5}
                                  : std::vector<int>{std::stoi(flags.robot)};
  }
  results->assign(robots.size(), RunResult());
  for (size_t i = 0; i < robots.size(); ++i) {
    RunResult& result = (*results)[i];
    if (flags.mrclam()) {
      MrclamOptions reader;
      reader.robot = robots[i];
      reader.max_time_s = flags.max_time_s.value_or(-1.0);
      reader.range_is_depth = flags.range_model == "depth";
      if (flags.range_offset_m) reader.range_offset_m = *flags.range_offset_m;
      if (flags.command_delay_s) reader.command_delay_s = *flags.command_delay_s;
      RSP_RETURN_IF_ERROR(ReadMrclam(flags.data, reader, &result.dataset));
    } else {
      VictoriaParkOptions reader;
      reader.raw_scans = flags.dataset == "victoria-park-raw";
      reader.max_scans = flags.max_scans.value_or(-1);
      reader.vehicle = options.motion.ackermann;
      reader.robot_T_laser = options.laser.robot_T_sensor;
      RSP_RETURN_IF_ERROR(ReadVictoriaPark(flags.data, reader, &result.dataset));
    }
    result.dead_reckoning = DeadReckon(result.dataset.messages, result.dataset.initial_pose,
                                       *core::MakeMotionModel(options.motion));
  }
  return core::Status::Ok();
}

// --from-time / --until-time cut each dataset to a slice of robot time (relative to its first
// message); --map reads the map file, and a slice then starts at the map's saved pose (the
// mapping run stopped there). Without a start pose (--relocalize) the session is told the
// origin, where its dead reckoning starts until it finds itself on the map.
core::Status SliceDatasets(const DatasetFlags& flags, const core::PipelineOptions& options,
                           std::vector<RunResult>* results, std::string* map_file) {
  if (flags.relocalize && (flags.map.empty() || flags.mode != "localization")) {
    return core::Status::InvalidArgument("--relocalize needs --map and --mode localization");
  }
  if (flags.from_time_s && flags.map.empty()) {
    return core::Status::InvalidArgument(
        "--from-time needs --map: a slice starts at the pose its map was saved at");
  }
  std::optional<core::Pose2> map_pose;
  if (!flags.map.empty()) {
    std::ifstream in(flags.map, std::ios::binary);
    if (!in) return core::Status::NotFound("cannot open map file " + flags.map);
    map_file->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    pb::SavedMap map;
    if (const core::Status decoded = proto::DecodeMapFile(*map_file, &map); !decoded.ok()) {
      return {decoded.code(), flags.map + ": " + decoded.message()};
    }
    map_pose = proto::FromProto(map.pose().pose());
    for (RunResult& result : *results) {
      for (const auto& landmark : map.landmarks()) {
        result.saved_map.emplace_back(landmark.x(), landmark.y());
      }
      result.map_reach_m = options.laser.max_range_m;
    }
  }
  for (RunResult& result : *results) {
    Dataset& d = result.dataset;
    if (d.messages.empty()) continue;
    const double start = d.messages.front().time();
    if (flags.from_time_s || flags.until_time_s) {
      const double from = start + flags.from_time_s.value_or(0.0);
      const double until = start + flags.until_time_s.value_or(1e300);
      std::vector<pb::SensorMessage> kept;
      for (auto& message : d.messages) {
        if (message.time() >= from && message.time() < until) kept.push_back(std::move(message));
      }
      if (kept.empty()) return core::Status::InvalidArgument("the time slice holds no message");
      d.messages = std::move(kept);
      d.duration_s = d.messages.back().time() - d.messages.front().time();
    }
    if (map_pose && flags.from_time_s) {
      d.initial_pose = *map_pose;
      d.initial_pose_method = "the map file's saved pose";
    }
    if (flags.relocalize) {
      d.initial_pose = {};
      d.initial_pose_method = "none (relocalization)";
    }
    result.dead_reckoning =
        DeadReckon(d.messages, d.initial_pose, *core::MakeMotionModel(options.motion));
  }
  return core::Status::Ok();
}

// Where the runs stream to: --server or a local rsp-server process, through --link when given.
struct Connection {
  std::unique_ptr<LocalServer> local_server;
  std::unique_ptr<LinkEmulator> link;
  std::string address;
};

core::Status Connect(const DatasetFlags& flags, Connection* connection) {
  connection->address = flags.server;
  if (connection->address.empty()) {
    core::Status status = LocalServer::Start(flags.server_binary, std::chrono::seconds(60),
                                             &connection->local_server);
    if (!status.ok()) return {status.code(), "starting a local server: " + status.message()};
    connection->address = connection->local_server->address();
  }
  if (flags.link.empty()) return core::Status::Ok();
  LinkOptions link_options;
  RSP_RETURN_IF_ERROR(ParseLinkSpec(flags.link, &link_options));
  const std::string& address = connection->address;
  const size_t colon = address.rfind(':');
  RSP_RETURN_IF_ERROR(LinkEmulator::Start(
      link_options, address.substr(0, colon),
      static_cast<uint16_t>(std::stoi(address.substr(colon + 1))), &connection->link));
  connection->address = "127.0.0.1:" + std::to_string(connection->link->port());
  return core::Status::Ok();
}

// Streams every dataset at once (one session each), with a progress line now and then, and
// scores each; the first failure, if any.
core::Status RunAndScore(const DatasetFlags& flags, const std::string& address,
                         const pb::SessionConfig& config, const std::string& map_file,
                         std::vector<RunResult>* results, std::ostream& err) {
  std::mutex progress_mutex;
  std::vector<std::thread> threads;
  for (auto& result : *results) {
    threads.emplace_back([&, r = &result] {
      DatasetRunOptions run_options;
      run_options.server = address;
      run_options.config = config;
      run_options.map_file = map_file;
      run_options.mode =
          flags.mode == "continue" ? pb::SESSION_MODE_CONTINUE : pb::SESSION_MODE_LOCALIZATION;
      run_options.relocalize = flags.relocalize;
      run_options.save_map = flags.save_map;
      run_options.keep_session = flags.keep_session;
      run_options.batch_ms = std::chrono::milliseconds(flags.batch_ms);
      const double start = r->dataset.messages.front().time();
      if (!flags.quiet) {
        run_options.on_progress = [&, r, start](double t) {
          std::lock_guard<std::mutex> lock(progress_mutex);
          err << "rsp-eval: " << r->dataset.name << " "
              << FormatFixed(100.0 * (t - start) / r->dataset.duration_s, 0) << "% ("
              << FormatFixed(t - start, 0) << " of " << FormatFixed(r->dataset.duration_s, 0)
              << " s)\n";
        };
      }
      r->status = RunDatasetThroughServer(r->dataset, run_options, &r->run);
      if (r->status.ok()) {
        Score(r, flags.score_from_time_s ? std::optional<double>(start + *flags.score_from_time_s)
                                         : std::nullopt);
      }
    });
  }
  for (auto& thread : threads) thread.join();
  for (const auto& result : *results) {
    if (!result.status.ok()) {
      return {result.status.code(), result.dataset.name + ": " + result.status.message()};
    }
  }
  return core::Status::Ok();
}

// A team session's merges and sightings of robots.
void AddTeamRows(const pb::TeamStatus& team, std::vector<ReportRow>* rows) {
  rows->push_back({"team", "one session, one map", false});
  for (const pb::TeamMergeEvent& merge : team.merges()) {
    const std::string robot = "robot" + std::to_string(merge.robot_id() + 1) + "_";
    rows->push_back({robot + "merge_time_s", FormatFixed(merge.robot_time(), 2)});
    rows->push_back({robot + "merge_sigma_m", FormatFixed(merge.sigma_m(), 3)});
    rows->push_back({robot + "merge_sigma_rad", FormatFixed(merge.sigma_rad(), 4)});
    rows->push_back({robot + "merge_evidence", merge.evidence(), false});
  }
  rows->push_back({"team_robot_sightings", std::to_string(team.robot_sightings())});
  rows->push_back({"team_sightings_applied", std::to_string(team.sightings_applied())});
  rows->push_back(
      {"team_sightings_rejected_by_gate", std::to_string(team.sightings_rejected_by_gate())});
  rows->push_back({"team_sightings_out_of_time", std::to_string(team.sightings_out_of_time())});
  rows->push_back({"team_sightings_unmerged", std::to_string(team.sightings_unmerged())});
  rows->push_back({"team_merges_refused", std::to_string(team.merges_refused())});
  rows->push_back({"team_reordered_inputs", std::to_string(team.reordered_inputs())});
}

// The report's rows: what ran, each run's figures (per robot when several), the link's.
std::vector<ReportRow> ReportRows(const DatasetFlags& flags, const core::PipelineOptions& options,
                                  const Connection& connection,
                                  const std::vector<RunResult>& results) {
  std::vector<ReportRow> rows = {
      {"dataset", flags.dataset, false},
      {"algorithm", core::AlgorithmName(options.algorithm), false},
      {"association", core::AssociationModeName(options.association.mode), false},
      {"server", flags.server.empty() ? "local process" : connection.address, false}};
  if (results.size() == 1) {
    AddRunRows(results[0], "", &rows);
  } else {
    double worst_ate = 0.0, worst_landmarks = 0.0, wall = 0.0;
    for (const auto& r : results) {
      AddRunRows(r, r.dataset.name.substr(r.dataset.name.find("robot")) + "_", &rows);
      worst_ate = std::max(worst_ate, r.truth->ate_rmse_m);
      if (r.landmarks) worst_landmarks = std::max(worst_landmarks, r.landmarks->rmse_fitted_m);
      wall = std::max(wall, r.run.wall_time_s);
    }
    rows.push_back({"robots", std::to_string(results.size())});
    if (flags.team) AddTeamRows(results[0].run.stats.team(), &rows);
    rows.push_back({"max_ate_rmse_m", FormatFixed(worst_ate, 4)});
    if (results[0].landmarks) {
      rows.push_back({"max_landmark_rmse_m", FormatFixed(worst_landmarks, 4)});
    }
    rows.push_back({"concurrent_wall_time_s", FormatFixed(wall, 2)});
  }
  if (connection.link) {
    const LinkStats stats = connection.link->stats();
    rows.push_back({"link", flags.link, false});
    rows.push_back({"link_connections", std::to_string(stats.connections)});
    rows.push_back({"link_refused_connections", std::to_string(stats.refused)});
    rows.push_back({"link_cuts", std::to_string(stats.cuts)});
    rows.push_back({"link_bytes_up", std::to_string(stats.bytes_up)});
    rows.push_back({"link_bytes_down", std::to_string(stats.bytes_down)});
  }
  return rows;
}

void AddExtractionRows(const ExtractionScore& extraction, const core::PipelineOptions& options,
                       bool has_reference, std::vector<ReportRow>* rows) {
  rows->push_back({"extraction_detections", std::to_string(extraction.detections)});
  if (!has_reference) {  // A recall of 0 against nothing would read as a broken extractor.
    rows->push_back({"extraction_reference", "no reference (no tree_detections.csv rows)", false});
    return;
  }
  rows->push_back({"extraction_reference_detections", std::to_string(extraction.reference)});
  rows->push_back({"extraction_max_range_m", FormatFixed(options.laser.max_range_m, 1)});
  rows->push_back({"extraction_recall", FormatFixed(extraction.recall, 4)});
  rows->push_back({"extraction_precision", FormatFixed(extraction.precision, 4)});
  rows->push_back({"extraction_mean_offset_m", FormatFixed(extraction.mean_offset_m, 3)});
}

// --out-dir: each run's CSVs, the detections of a raw run, and with --plot the PNGs.
core::Status WriteOutDir(const DatasetFlags& flags, const std::vector<RunResult>& results,
                         const std::vector<core::ObservationSet>& detections,
                         const ExtractionScore& extraction) {
  const std::string& dir = flags.out_dir;
  for (const auto& r : results) RSP_RETURN_IF_ERROR(WriteCsvs(r, dir, r.dataset.name));
  if (!detections.empty()) {
    RSP_RETURN_IF_ERROR(WriteDetectionsCsv(results[0].dataset, detections, extraction,
                                           dir + "/" + flags.dataset + "_detections.csv"));
  }
  if (!flags.plot) return core::Status::Ok();
  std::string command = "/usr/bin/python3 '" RSP_PLOT_SCRIPT "' '" + dir + "'";
  for (const auto& r : results) command += " " + r.dataset.name;
  if (std::system(command.c_str()) != 0) {
    return core::Status::FailedPrecondition("plotting failed (" + command + ")");
  }
  return core::Status::Ok();
}

}  // namespace

int RunDatasetEvalCommand(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err) {
  DatasetFlags flags;
  CLI::App app(
      "Streams a recorded dataset through rsp-server (a local rsp-server process on a loopback "
      "port unless --server is given), scores the estimate against the dataset's ground truth and "
      "prints a table.",
      "rsp-eval --dataset");
  AddDatasetOptions(&app, &flags);
  if (const int exit_code = common::ParseCommandLine(&app, args, out, err); exit_code >= 0) {
    return exit_code;
  }
  if (!UseChannelSecurity(flags.security, {flags.server}, "rsp-eval", err)) return 2;
  // Each step's failure: its message, and exit 2 for what the command line got wrong.
  auto fail = [&](const core::Status& status, int exit_code) {
    err << "rsp-eval: " << status.message() << "\n";
    return exit_code;
  };
  if (!flags.out_dir.empty()) {  // Made before the run, so that a long run cannot fail at its end.
    std::error_code error;
    std::filesystem::create_directories(flags.out_dir, error);
    if (error) {
      return fail(
          core::Status::FailedPrecondition("cannot make " + flags.out_dir + ": " + error.message()),
          1);
    }
  }
  pb::SessionConfig config;
  core::PipelineOptions options;
  if (core::Status status = LoadSessionConfig(flags, &config, &options); !status.ok()) {
    return fail({status.code(), "config: " + status.message()}, 2);
  }
  std::vector<RunResult> results;
  if (core::Status status = ReadDatasets(flags, options, &results); !status.ok()) {
    return fail(status, 1);
  }
  Connection connection;
  if (core::Status status = Connect(flags, &connection); !status.ok()) {
    return fail(status, flags.link.empty() ? 1 : 2);
  }
  std::string map_file;
  if (core::Status status = SliceDatasets(flags, options, &results, &map_file); !status.ok()) {
    return fail(status, 2);
  }
  if (flags.team && (!flags.several_robots() || !flags.map.empty())) {
    return fail(core::Status::InvalidArgument("--team is for --dataset mrclam --robot all or "
                                              "--dataset simulated, mapping (no --map)"),
                2);
  }
  for (const int unknown : flags.unknown_starts) {
    if (unknown > static_cast<int>(results.size())) {
      return fail(core::Status::InvalidArgument("--unknown-starts " + std::to_string(unknown) +
                                                ": the team has robots 1 to " +
                                                std::to_string(results.size())),
                  2);
    }
  }
  if (!flags.team &&
      (flags.no_sightings || !flags.unknown_starts.empty() || !flags.team_config.empty())) {
    return fail(core::Status::InvalidArgument(
                    "--no-sightings, --unknown-starts and --team-config need --team"),
                2);
  }
  if (core::Status status =
          flags.team ? RunTeamAndScore(flags, connection.address, config, &results, err)
                     : RunAndScore(flags, connection.address, config, map_file, &results, err);
      !status.ok()) {
    return fail(status, 1);
  }
  std::vector<ReportRow> rows = ReportRows(flags, options, connection, results);
  std::vector<core::ObservationSet> detections;
  ExtractionScore extraction;
  if (flags.dataset == "victoria-park-raw") {
    const core::Status status =
        ScoreOwnExtraction(results[0].dataset, options, &detections, &extraction);
    if (!status.ok()) return fail({status.code(), "extraction: " + status.message()}, 1);
    // The extraction rows stand before the link's, as they always have.
    std::vector<ReportRow> extraction_rows;
    AddExtractionRows(extraction, options, !results[0].dataset.reference_detections.empty(),
                      &extraction_rows);
    const auto link_row = std::find_if(rows.begin(), rows.end(),
                                       [](const ReportRow& row) { return row.key == "link"; });
    rows.insert(link_row, extraction_rows.begin(), extraction_rows.end());
  }
  out << "RSP dataset evaluation\n";
  PrintReport(rows, out);
  if (!flags.json.empty()) {
    std::ofstream file(flags.json);
    WriteJson(rows, file);
    if (!file) return fail(core::Status::FailedPrecondition("cannot write " + flags.json), 1);
  }
  if (!flags.tum.empty()) {
    if (core::Status status = WriteTums(flags.tum, results); !status.ok()) return fail(status, 1);
  }
  if (!flags.out_dir.empty()) {
    if (core::Status status = WriteOutDir(flags, results, detections, extraction); !status.ok()) {
      return fail(status, 1);
    }
    out << "CSV written to " << flags.out_dir << "\n";
  }
  // A score over part of the run is not the run's score: said, and not a success.
  int incomplete = 0;
  for (const auto& result : results) {
    if (const std::string missing = MissingSamples(result); !missing.empty()) {
      err << "rsp-eval: DATA MISSING: " << result.dataset.name << ": " << missing << "\n";
      ++incomplete;
    }
  }
  return incomplete > 0 ? 1 : 0;
}

}  // namespace rsp::clients
