// rsp-player-sim: a simulated robot behind the Player protocol (position2d:0 + laser:0), fed by
// the RSP simulator or a writelog file, for the bridge's tests and the demo.
#include <csignal>
#include <fstream>
#include <iostream>
#include <map>
#include <string>

#include "clients/player/player_sim_server.h"

namespace {

constexpr char kUsage[] = R"(usage: rsp-player-sim [options]
Serves a robot over the Player 2.x/3.x protocol (PUSH and PULL data modes, device
subscription, geometry requests) until SIGINT/SIGTERM.

  --listen HOST:PORT   address (default 127.0.0.1:6665; port 0 picks one)
  --port-file FILE     write the chosen port to FILE once listening
  --scenario NAME      simulated robot: case-study-one (default), case-study-one-walls, loop-4x4
  --seed N             simulator seed (default 1)
  --laps N             override the scenario's laps
  --log FILE           replay a writelog 0.3.0 file instead of simulating
  --speed X            multiple of real time (default 1; 0: as fast as the client reads)
  --one-robot          one run for all clients, going on in real time from the first: a
                       client that reconnects gets it from there (a real robot's Player
                       server); default: each client its own run
  --help               this text
Each client gets its own run from the start (or, --one-robot, the rest of the one run), from its
first subscription; its connection is closed when the data ends.
)";

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> flags = {{"--listen", "127.0.0.1:6665"},
                                              {"--scenario", "case-study-one"},
                                              {"--seed", "1"},
                                              {"--speed", "1"}};
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (arg == "--one-robot") {
      flags[arg] = "1";
      continue;
    }
    if (arg.rfind("--", 0) != 0 || i + 1 >= argc) {
      std::cerr << "rsp-player-sim: bad argument '" << arg << "'\n" << kUsage;
      return 2;
    }
    flags[arg] = argv[++i];
  }
  rsp::player::PlayerSimOptions options;
  uint64_t seed = 1;
  int laps = 0;
  try {
    const std::string listen = flags["--listen"];
    options.host = listen.substr(0, listen.rfind(':'));
    options.port = static_cast<uint16_t>(std::stoi(listen.substr(listen.rfind(':') + 1)));
    options.speed = std::stod(flags["--speed"]);
    options.one_robot = flags.count("--one-robot") > 0;
    seed = std::stoull(flags["--seed"]);
    if (flags.count("--laps")) laps = std::stoi(flags["--laps"]);
  } catch (const std::exception&) {
    std::cerr << "rsp-player-sim: --listen HOST:PORT, --speed, --seed and --laps take numbers\n";
    return 2;
  }
  rsp::player::PlayerSimServer::SourceFactory factory;
  if (flags.count("--log")) {
    const std::string path = flags["--log"];
    std::unique_ptr<rsp::player::DataSource> probe;
    const auto status = rsp::player::MakeLogSource(path, &probe);
    if (!status.ok()) {
      std::cerr << "rsp-player-sim: " << status.message() << "\n";
      return 1;
    }
    factory = [path] {
      std::unique_ptr<rsp::player::DataSource> source;
      rsp::player::MakeLogSource(path, &source);
      return source;
    };
  } else {
    auto scenario = rsp::core::sim::ScenarioByName(flags["--scenario"], seed);
    if (!scenario) {
      std::cerr << "rsp-player-sim: unknown scenario '" << flags["--scenario"] << "'\n";
      return 2;
    }
    if (laps > 0) scenario->laps = laps;
    factory = [scenario = *scenario, seed] {
      return rsp::player::MakeSimulatorSource(scenario, {}, seed);
    };
  }
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::unique_ptr<rsp::player::PlayerSimServer> server;
  const auto status = rsp::player::PlayerSimServer::Start(options, factory, &server);
  if (!status.ok()) {
    std::cerr << "rsp-player-sim: " << status.message() << "\n";
    return 1;
  }
  std::cout << "rsp-player-sim: Player server on " << options.host << ":" << server->port() << "\n"
            << std::flush;
  if (flags.count("--port-file")) {
    const std::string file = flags["--port-file"];
    std::ofstream(file + ".tmp") << server->port() << "\n";
    std::rename((file + ".tmp").c_str(), file.c_str());
  }
  int signal = 0;
  sigwait(&signals, &signal);
  server->Stop();
  return 0;
}
