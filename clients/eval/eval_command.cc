#include "clients/eval/eval_command.h"

#include <fstream>
#include <functional>
#include <map>
#include <optional>

#include "clients/eval/dataset_command.h"
#include "clients/eval/eval_report.h"
#include "clients/eval/remote_experiment.h"
#include "core/eval/experiment.h"

namespace rsp::clients {
namespace {

constexpr char kUsage[] = R"(usage: rsp-eval [options]
Runs a simulated SLAM experiment and prints the paper's accuracy/timing table: in process, or
with --server through rsp-server (create a session, stream the robot, watch, score).

  --scenario NAME        case-study-one (default), case-study-one-walls, loop-4x4,
                         generated-N (N landmarks on a 2 m grid)
  --algorithm NAME       ekf (default), mpf or fastslam2
  --seed N               simulator seed (default 1)
  --laps N               override the scenario's lap count
  --range-sigma M        laser range noise per beam, metres (default: scenario's, 0.01)
  --max-range M          usable laser range, metres (default: scenario's)
  --wheel-sigma S        wheel error, metres per sqrt(metre) (default 0.002)
  --kappa K              process noise tuning factor (paper Eq. 3, default 1)
  --particles N          mpf / fastslam2: pose particles (default 100)
  --landmark-particles N mpf: particles per landmark filter (default 10)
  --filter-seed N        mpf / fastslam2: the filter's generator seed (default: --seed)
  --noise LAW            mpf: gaussian (default, the paper's) or student-t
  --student-t-dof NU     mpf with --noise student-t: degrees of freedom > 2 (default 4)
  --server HOST:PORT     run remotely through this rsp-server
  --session-id ID        remote: propose this session id
  --realtime             remote: stream at the robot's clock (default: as fast as acknowledged)
  --external-robot       remote: create and watch the session, but let another client (e.g.
                         rsp-player-bridge from rsp-player-sim with the same scenario and seed)
                         stream the robot; score once the whole run is applied
  --robot-timeout S      external robot: give up after S seconds without progress (default 60)
  --keep-session         remote: leave the session on the server afterwards
  --json FILE            also write every figure as a flat JSON object
  --trajectory-csv FILE  write estimate, truth and dead reckoning per scan
  --map-csv FILE         write the final map (confirmed and tentative landmarks)
  --help                 this text
With --dataset NAME: a recorded dataset instead (rsp-eval --dataset x --help).
)";

}  // namespace

int RunEvalCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  if (std::find(args.begin(), args.end(), "--dataset") != args.end()) {
    return RunDatasetEvalCommand(args, out, err);
  }
  std::map<std::string, std::string> flags = {
      {"--scenario", "case-study-one"}, {"--algorithm", "ekf"}, {"--seed", "1"}};
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--help" || args[i] == "-h") {
      out << kUsage;
      return 0;
    }
    if (args[i] == "--realtime" || args[i] == "--keep-session" || args[i] == "--external-robot") {
      flags[args[i]] = "1";
      continue;
    }
    static const char* kKnown[] = {"--scenario",       "--algorithm",
                                   "--seed",           "--laps",
                                   "--range-sigma",    "--max-range",
                                   "--wheel-sigma",    "--kappa",
                                   "--particles",      "--landmark-particles",
                                   "--filter-seed",    "--noise",
                                   "--student-t-dof",  "--json",
                                   "--trajectory-csv", "--map-csv",
                                   "--server",         "--session-id",
                                   "--robot-timeout"};
    if (std::find(std::begin(kKnown), std::end(kKnown), args[i]) == std::end(kKnown)) {
      err << "rsp-eval: unknown option '" << args[i] << "'\n" << kUsage;
      return 2;
    }
    if (i + 1 >= args.size()) {
      err << "rsp-eval: option " << args[i] << " needs a value\n";
      return 2;
    }
    flags[args[i]] = args[i + 1];
    ++i;
  }
  auto number = [&](const std::string& flag) -> std::optional<double> {
    const auto it = flags.find(flag);
    if (it == flags.end()) return std::nullopt;
    return ParseNumber(it->second);
  };
  for (const char* flag : {"--seed", "--laps", "--range-sigma", "--max-range", "--wheel-sigma",
                           "--kappa", "--robot-timeout", "--particles", "--landmark-particles",
                           "--filter-seed", "--student-t-dof"}) {
    if (flags.count(flag) && !number(flag)) {
      err << "rsp-eval: " << flag << " needs a number, got '" << flags[flag] << "'\n";
      return 2;
    }
  }

  const uint64_t seed = static_cast<uint64_t>(*number("--seed"));
  auto scenario = core::sim::ScenarioByName(flags["--scenario"], seed);
  if (!scenario) {
    err << "rsp-eval: unknown scenario '" << flags["--scenario"] << "'\n";
    return 2;
  }
  const auto algorithm = core::ParseAlgorithm(flags["--algorithm"]);
  if (!algorithm) {
    err << "rsp-eval: unknown algorithm '" << flags["--algorithm"] << "'\n";
    return 2;
  }
  if (auto laps = number("--laps")) scenario->laps = static_cast<int>(*laps);
  if (auto sigma = number("--range-sigma")) scenario->laser.range_sigma_m = *sigma;
  if (auto range = number("--max-range")) scenario->laser.max_range_m = *range;
  core::sim::SimulatorOptions simulator;
  if (auto wheel = number("--wheel-sigma")) simulator.wheel_sigma_per_sqrt_m = *wheel;
  core::PipelineOptions options = core::DefaultPipelineOptions(*scenario);
  options.algorithm = *algorithm;
  if (auto kappa = number("--kappa")) options.motion.noise.kappa = *kappa;
  options.particles.seed = static_cast<uint64_t>(number("--filter-seed").value_or(seed));
  if (auto n = number("--particles")) options.particles.pose_particles = static_cast<int>(*n);
  if (flags.count("--noise")) {
    if (flags["--noise"] != "gaussian" && flags["--noise"] != "student-t") {
      err << "rsp-eval: --noise is gaussian or student-t, got '" << flags["--noise"] << "'\n";
      return 2;
    }
    if (flags["--noise"] == "student-t") {
      options.particles.noise.type = core::NoiseDistributionType::kStudentT;
    }
  }
  if (auto nu = number("--student-t-dof")) options.particles.noise.student_t_dof = *nu;
  if (auto n = number("--landmark-particles")) {
    options.particles.landmark_particles = static_cast<int>(*n);
  }

  core::ExperimentResult result;
  RemoteFacts facts;
  const bool remote = flags.count("--server") > 0;
  core::Status status;
  if (remote) {
    RemoteOptions remote_options;
    remote_options.server = flags["--server"];
    remote_options.session_id = flags.count("--session-id") ? flags["--session-id"] : "";
    remote_options.realtime = flags.count("--realtime") > 0;
    remote_options.keep_session = flags.count("--keep-session") > 0;
    if (flags.count("--external-robot")) {
      const double timeout = number("--robot-timeout").value_or(60.0);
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
                                 !remote                           ? "in-process"
                                 : flags.count("--external-robot") ? "external-robot"
                                                                   : "remote",
                                 false});
  if (remote) {
    rows.push_back({"server", flags["--server"], false});
    rows.push_back({"session_id", facts.session_id, false});
    if (!flags.count("--external-robot")) {  // Else the robot's own client streamed it.
      rows.push_back({"bytes_sent", std::to_string(facts.bytes_sent)});
      rows.push_back({"reconnects", std::to_string(facts.reconnects)});
      rows.push_back({"rejected_messages", std::to_string(facts.rejected)});
    }
    rows.push_back({"watcher_updates", std::to_string(facts.watcher_updates)});
    rows.push_back({"watcher_conflated_updates", std::to_string(facts.conflated_updates)});
  }
  out << "RSP evaluation (" << (remote ? "remote, " + flags["--server"] : "in process") << ")\n";
  PrintReport(rows, out);
  // Each optional output file: flag, writer.
  const std::pair<const char*, std::function<void(std::ostream&)>> outputs[] = {
      {"--json", [&](std::ostream& file) { WriteJson(rows, file); }},
      {"--trajectory-csv", [&](std::ostream& file) { WriteTrajectoryCsv(result, file); }},
      {"--map-csv", [&](std::ostream& file) { WriteMapCsv(result, file); }},
  };
  for (const auto& [flag, write] : outputs) {
    if (!flags.count(flag)) continue;
    std::ofstream file(flags[flag]);
    write(file);
    if (!file) {
      err << "rsp-eval: cannot write " << flags[flag] << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace rsp::clients
