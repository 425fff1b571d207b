// rsp-player-sim: a simulated robot behind the Player protocol (position2d:0 + laser:0), fed by
// the RSP simulator or a writelog file, for the bridge's tests and the demo.
#include <csignal>
#include <fstream>
#include <iostream>
#include <string>

#include "clients/player/player_sim_server.h"
#include "common/command_line.h"
#include "core/sim/scenario.h"

int main(int argc, char** argv) {
  rsp::clients::PlayerSimOptions options;
  std::string listen = "127.0.0.1:6665", port_file, scenario_name = "case-study-one", log_path;
  uint64_t seed = 1;
  int laps = 0, robots = 1, robot = 1;
  double speed = 1.0;
  CLI::App app(
      "Serves a robot over the Player 2.x/3.x protocol (PUSH and PULL data modes, device "
      "subscription, geometry requests) until SIGINT/SIGTERM. Each client gets its own run from "
      "the start (or, --one-robot, the rest of the one run), from its first subscription; its "
      "connection is closed when the data ends.",
      "rsp-player-sim");
  app.add_option("--listen", listen, "address (port 0 picks one)")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  app.add_option("--port-file", port_file, "write the chosen port to FILE once listening");
  app.add_option("--scenario", scenario_name,
                 "simulated robot: case-study-one, case-study-one-walls, loop-4x4")
      ->capture_default_str();
  app.add_option("--seed", seed, "simulator seed")->capture_default_str();
  app.add_option("--laps", laps, "override the scenario's laps")->check(rsp::common::kNonNegative);
  app.add_option("--robots", robots,
                 "a team of N robots on the scenario's loop, spread evenly along it (as rsp-eval "
                 "--dataset simulated spreads them); this server is --robot K of them")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  app.add_option("--robot", robot,
                 "with --robots: which robot this server is, 1 to N (its seed is --seed + K - 1)")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  app.add_option("--log", log_path, "replay a writelog 0.3.0 file instead of simulating")
      ->check(CLI::ExistingFile);
  app.add_option("--speed", speed,
                 "multiple of real time (0: as fast as it goes: PUSH waits for the client, PULL "
                 "overflows Player's 1024-message queue as real Player would)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--start-delay", options.start_delay_s,
                 "seconds from a client's first subscription to its first data (0: at once, as "
                 "Player's readlog starts playback)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--go-silent-after", options.silent_after_s,
                 "stop sending at this robot time but keep the connection open, as a hung robot "
                 "does (PULL requests get their ACK and no SYNCH)")
      ->check(rsp::common::kNonNegative);
  app.add_flag("--one-robot", options.one_robot,
               "one run for all clients, going on in real time from the first: a client that "
               "reconnects gets it from there (a real robot's Player server)");
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  options.host = listen.substr(0, listen.rfind(':'));
  options.port = static_cast<uint16_t>(std::stoi(listen.substr(listen.rfind(':') + 1)));
  options.speed = speed;
  rsp::clients::PlayerSimServer::SourceFactory factory;
  if (!log_path.empty()) {
    if (robots > 1) {
      std::cerr << "rsp-player-sim: --robots simulates a team; a --log holds one robot\n";
      return 2;
    }
    const std::string path = log_path;
    std::unique_ptr<rsp::clients::DataSource> probe;
    const auto status = rsp::clients::MakeLogSource(path, &probe);
    if (!status.ok()) {
      std::cerr << "rsp-player-sim: " << status.message() << "\n";
      return 1;
    }
    factory = [path] {
      std::unique_ptr<rsp::clients::DataSource> source;
      rsp::clients::MakeLogSource(path, &source);
      return source;
    };
  } else {
    auto scenario = rsp::core::ScenarioByName(scenario_name, seed);
    if (!scenario) {
      std::cerr << "rsp-player-sim: unknown scenario '" << scenario_name << "'\n";
      return 2;
    }
    if (laps > 0) scenario->laps = laps;
    if (robot > robots || (robots > 1 && !scenario->closed_loop)) {
      std::cerr << "rsp-player-sim: --robot " << robot << " of --robots " << robots
                << (robot > robots ? ": no such robot" : ": the scenario is not a loop") << "\n";
      return 2;
    }
    if (robots > 1) {
      scenario = rsp::core::SpreadAlongTheLoop(*scenario, robots)[robot - 1];
      seed += static_cast<uint64_t>(robot - 1);
    }
    const rsp::core::Pose2& start = scenario->initial_pose;
    std::cout << "rsp-player-sim: " << scenario->name << " starts at x " << start.x << " y "
              << start.y << " theta " << start.theta << "\n";
    factory = [scenario = *scenario, seed] {
      return rsp::clients::MakeSimulatorSource(scenario, {}, seed);
    };
  }
  const sigset_t signals = rsp::common::BlockStopSignals();
  std::unique_ptr<rsp::clients::PlayerSimServer> server;
  const auto status = rsp::clients::PlayerSimServer::Start(options, factory, &server);
  if (!status.ok()) {
    std::cerr << "rsp-player-sim: " << status.message() << "\n";
    return 1;
  }
  std::cout << "rsp-player-sim: Player server on " << options.host << ":" << server->port() << "\n"
            << std::flush;
  if (!port_file.empty() && !rsp::common::WritePortFile(port_file, server->port())) {
    std::cerr << "rsp-player-sim: cannot write --port-file " << port_file << "\n";
    return 1;
  }
  rsp::common::WaitForStopSignal(signals);
  server->Stop();
  return 0;
}
