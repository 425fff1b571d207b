#include "clients/eval/eval_command.h"

#include <algorithm>
#include <fstream>
#include <functional>
#include <optional>

#include "clients/eval/dataset_command.h"
#include "clients/eval/eval_report.h"
#include "clients/eval/remote_experiment.h"
#include "clients/lib/channel_security.h"
#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "core/eval/experiment.h"

namespace rsp::clients {
namespace {

// Everything the simulated experiment's command line says.
struct EvalFlags {
  ChannelSecurity security;  // How --server is reached.
  std::string scenario = "case-study-one", algorithm = "ekf", noise, server, session_id, json,
              trajectory_csv, map_csv, tum;
  uint64_t seed = 1;
  std::optional<int> laps, particles, landmark_particles;
  std::optional<uint64_t> filter_seed;
  std::optional<double> range_sigma, max_range, wheel_sigma, kappa, student_t_dof;
  double robot_timeout_s = 60.0;
  bool realtime = false, external_robot = false, keep_session = false;
  int batch_ms = 100;  // Remote: the streamer's batch span.
};

void AddEvalOptions(CLI::App* app, EvalFlags* f) {
  app->add_option("--scenario", f->scenario,
                  "case-study-one, case-study-one-walls, loop-4x4, generated-N (N landmarks on "
                  "a 2 m grid)")
      ->capture_default_str();
  app->add_option("--algorithm", f->algorithm, "ekf, mpf, fastslam2 or smoother")
      ->check(CLI::IsMember({"ekf", "mpf", "fastslam2", "smoother"}))
      ->capture_default_str();
  app->add_option("--seed", f->seed, "simulator seed")->capture_default_str();
  app->add_option("--laps", f->laps, "override the scenario's lap count");
  app->add_option("--range-sigma", f->range_sigma, "laser range noise per beam, metres");
  app->add_option("--max-range", f->max_range, "usable laser range, metres");
  app->add_option("--wheel-sigma", f->wheel_sigma, "wheel error, metres per sqrt(metre)");
  app->add_option("--kappa", f->kappa, "process noise tuning factor (paper Eq. 3)");
  app->add_option("--particles", f->particles, "mpf / fastslam2: pose particles (default 100)");
  app->add_option("--landmark-particles", f->landmark_particles,
                  "mpf: particles per landmark filter (default 10)");
  app->add_option("--filter-seed", f->filter_seed,
                  "mpf / fastslam2: the filter's generator seed (default: --seed)");
  app->add_option("--noise", f->noise, "mpf: gaussian (the paper's) or student-t")
      ->check(CLI::IsMember({"gaussian", "student-t"}));
  app->add_option("--student-t-dof", f->student_t_dof,
                  "mpf with --noise student-t: degrees of freedom > 2 (default 4)");
  app->add_option("--server", f->server, "run remotely through this rsp-server")
      ->check(common::kHostPort);
  AddChannelSecurityFlags(app, &f->security);
  app->add_option("--session-id", f->session_id, "remote: propose this session id");
  app->add_flag("--realtime", f->realtime,
                "remote: stream at the robot's clock (default: as fast as acknowledged)");
  app->add_flag("--external-robot", f->external_robot,
                "remote: create and watch the session, but let another client (e.g. "
                "rsp-player-bridge from rsp-player-sim with the same scenario and seed) stream "
                "the robot; score once the whole run is applied");
  app->add_option("--robot-timeout", f->robot_timeout_s,
                  "external robot: give up after S seconds without progress")
      ->check(common::kPositive)
      ->capture_default_str();
  app->add_option("--batch-ms", f->batch_ms,
                  "remote: the stream's batch span in ms (0: every input in a message of its own)")
      ->check(CLI::Range(0, static_cast<int>(kMaxBatchMs.count())))
      ->capture_default_str();
  app->add_flag("--keep-session", f->keep_session,
                "remote: leave the session on the server afterwards");
  app->add_option("--json", f->json, "also write every figure as a flat JSON object");
  app->add_option("--trajectory-csv", f->trajectory_csv,
                  "write estimate, truth and dead reckoning per scan");
  app->add_option("--map-csv", f->map_csv,
                  "write the final map (confirmed and tentative landmarks)");
  app->add_option("--tum", f->tum, "write the estimated trajectory as a TUM file (evo_ape tum)");
}

}  // namespace

int RunEvalCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  if (std::find(args.begin(), args.end(), "--dataset") != args.end()) {
    return RunDatasetEvalCommand(args, out, err);
  }
  EvalFlags flags;
  CLI::App app(
      "Runs a simulated SLAM experiment and prints the paper's accuracy/timing table: in "
      "process, or with --server through rsp-server (create a session, stream the robot, watch, "
      "score). With --dataset NAME: a recorded dataset instead (rsp-eval --dataset x --help).",
      "rsp-eval");
  AddEvalOptions(&app, &flags);
  if (const int exit_code = common::ParseCommandLine(&app, args, out, err); exit_code >= 0) {
    return exit_code;
  }
  if (!UseChannelSecurity(flags.security, {flags.server}, "rsp-eval", err)) return 2;
  const uint64_t seed = flags.seed;
  auto scenario = core::ScenarioByName(flags.scenario, seed);
  if (!scenario) {
    err << "rsp-eval: unknown scenario '" << flags.scenario << "'\n";
    return 2;
  }
  const auto algorithm = core::ParseAlgorithm(flags.algorithm);
  if (flags.laps) scenario->laps = *flags.laps;
  if (flags.range_sigma) scenario->laser.range_sigma_m = *flags.range_sigma;
  if (flags.max_range) scenario->laser.max_range_m = *flags.max_range;
  core::SimulatorOptions simulator;
  if (flags.wheel_sigma) simulator.wheel_sigma_per_sqrt_m = *flags.wheel_sigma;
  core::PipelineOptions options = core::DefaultPipelineOptions(*scenario);
  options.algorithm = *algorithm;
  if (flags.kappa) options.motion.noise.kappa = *flags.kappa;
  options.particles.seed = flags.filter_seed.value_or(seed);
  if (flags.particles) options.particles.pose_particles = *flags.particles;
  if (flags.noise == "student-t") {
    options.particles.noise.type = core::NoiseDistributionType::kStudentT;
  }
  if (flags.student_t_dof) options.particles.noise.student_t_dof = *flags.student_t_dof;
  if (flags.landmark_particles) options.particles.landmark_particles = *flags.landmark_particles;

  core::ExperimentResult result;
  RemoteFacts facts;
  const bool remote = !flags.server.empty();
  core::Status status;
  if (remote) {
    RemoteOptions remote_options;
    remote_options.server = flags.server;
    remote_options.session_id = flags.session_id;
    remote_options.realtime = flags.realtime;
    remote_options.keep_session = flags.keep_session;
    remote_options.batch_ms = std::chrono::milliseconds(flags.batch_ms);
    if (flags.external_robot) {
      const double timeout = flags.robot_timeout_s;
      status = RunExternalRobotExperiment(
          remote_options, *scenario, simulator, options, seed, timeout,
          [&](const std::string& id) {
            out << "rsp-eval: session '" << id << "' is ready; waiting for the robot\n"
                << std::flush;
          },
          &result, &facts);
    } else {
      status =
          RunRemoteExperiment(remote_options, *scenario, simulator, options, seed, &result, &facts);
    }
  } else {
    status = core::RunSimulatedExperiment(*scenario, simulator, options, seed, &result);
  }
  if (!status.ok()) {
    err << "rsp-eval: " << status.message() << "\n";
    return 1;
  }
  const RunDescription run{scenario->name,
                           core::AlgorithmName(*algorithm),
                           seed,
                           scenario->laps,
                           scenario->laser.range_sigma_m,
                           scenario->laser.max_range_m,
                           simulator.wheel_sigma_per_sqrt_m,
                           simulator.left_wheel_scale_error,
                           simulator.right_wheel_scale_error};
  auto rows = BuildReport(run, result);
  rows.insert(rows.begin() + 2, {"mode",
                                 !remote                ? "in-process"
                                 : flags.external_robot ? "external-robot"
                                                        : "remote",
                                 false});
  if (remote) {
    rows.push_back({"server", flags.server, false});
    rows.push_back({"session_id", facts.session_id, false});
    if (!flags.external_robot) {  // Else the robot's own client streamed it.
      rows.push_back({"bytes_sent", std::to_string(facts.bytes_sent)});
      rows.push_back({"reconnects", std::to_string(facts.reconnects)});
      rows.push_back({"rejected_messages", std::to_string(facts.rejected)});
    }
    rows.push_back({"watcher_updates", std::to_string(facts.watcher_updates)});
    rows.push_back({"watcher_conflated_updates", std::to_string(facts.conflated_updates)});
    rows.push_back({"watcher_reconnects", std::to_string(facts.watcher_reconnects)});
    rows.push_back({"samples_from_trajectory", std::to_string(facts.samples_from_trajectory)});
    rows.push_back({"scored_samples",
                    std::to_string(facts.expected_samples - facts.missed_samples) + " of " +
                        std::to_string(facts.expected_samples),
                    false});
  }
  out << "RSP evaluation (" << (remote ? "remote, " + flags.server : "in process") << ")\n";
  PrintReport(rows, out);
  // Each optional output file: its path, its writer.
  const std::pair<const std::string*, std::function<void(std::ostream&)>> outputs[] = {
      {&flags.json, [&](std::ostream& file) { WriteJson(rows, file); }},
      {&flags.trajectory_csv, [&](std::ostream& file) { WriteTrajectoryCsv(result, file); }},
      {&flags.map_csv, [&](std::ostream& file) { WriteMapCsv(result, file); }},
      {&flags.tum, [&](std::ostream& file) { WriteTrajectoryTum(result, file); }},
  };
  for (const auto& [path, write] : outputs) {
    if (path->empty()) continue;
    std::ofstream file(*path);
    write(file);
    if (!file) {
      err << "rsp-eval: cannot write " << *path << "\n";
      return 1;
    }
  }
  if (facts.missed_samples > 0) {  // A score over part of the run is not the run's score.
    err << "rsp-eval: DATA MISSING: scored " << facts.expected_samples - facts.missed_samples
        << " of " << facts.expected_samples << " scan ticks (" << facts.missed_samples
        << " without an estimate the watcher heard of)\n";
    return 1;
  }
  return 0;
}

}  // namespace rsp::clients
