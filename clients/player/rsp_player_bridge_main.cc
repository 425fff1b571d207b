// rsp-player-bridge: the robot-side client. Reads position2d and laser from a Player server and
// streams them into an rsp-server session.
#include <cstdio>
#include <iostream>
#include <map>
#include <mutex>
#include <string>

#include "clients/player/bridge.h"
#include "proto/config_file.h"

namespace {

constexpr char kUsage[] = R"(usage: rsp-player-bridge --server HOST:PORT --session ID [options]
Subscribes to position2d and laser on a Player 2.x/3.x server (or reads a Player log file)
and streams odometry and raw scans, with the Player timestamps, into an rsp-server session
until the Player side (or the log) ends. On a link slower than the data, odometry is always
sent and scans are thinned (every 2nd above half of --max-unacked waiting, every 4th above
three quarters, none at the limit); the summary counts them.

  --player HOST:PORT     Player server (default 127.0.0.1:6665)
  --position2d N         position2d index (default 0)
  --laser N              laser index (default 0)
  --ranger               read the laser through Player 3's ranger interface (ranger:N)
  --mode pull|push       Player data mode (default pull, as Player's own client)
  --config FILE          create the session from this config (text format or .json)
  --attach               stream into an existing session instead of creating one
  --extract              bandwidth mode: extract cylinders here (with the session's config) and
                         send range-bearing observations instead of raw scans
  --initial-pose X,Y,TH  the robot's start pose for a created session (default 0,0,0)
  --player-timeout-ms N  a silent Player link longer than this is lost (default 5000)
  --player-reconnect-s S a lost Player link is retried this long (backoff 0.1-1 s), then the
                         run ends (default 0: the first loss ends it)
  --log FILE             replay this Player writelog 0.3.0 file instead of a Player server
  --log-speed X          log replay at X times the recorded rate (default 1); 0: as fast as
                         the server acknowledges (no thinning)
  --max-unacked N        messages held for the server until acknowledged (default 20000)
  --help                 this text
)";

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> flags = {{"--player", "127.0.0.1:6665"}, {"--mode", "pull"}};
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (arg == "--attach" || arg == "--extract" || arg == "--ranger") {
      flags[arg] = "1";
      continue;
    }
    if (arg.rfind("--", 0) != 0 || i + 1 >= argc) {
      std::cerr << "rsp-player-bridge: bad argument '" << arg << "'\n" << kUsage;
      return 2;
    }
    flags[arg] = argv[++i];
  }
  if (!flags.count("--server") || !flags.count("--session")) {
    std::cerr << "rsp-player-bridge: --server and --session are required\n" << kUsage;
    return 2;
  }
  rsp::player::BridgeOptions options;
  options.server = flags["--server"];
  options.session_id = flags["--session"];
  options.create_session = !flags.count("--attach");
  options.pull = flags["--mode"] != "push";
  options.extract_on_robot = flags.count("--extract") > 0;
  options.ranger = flags.count("--ranger") > 0;
  try {
    const std::string player = flags["--player"];
    options.player_host = player.substr(0, player.rfind(':'));
    options.player_port = static_cast<uint16_t>(std::stoi(player.substr(player.rfind(':') + 1)));
    if (flags.count("--position2d"))
      options.position2d_index = static_cast<uint16_t>(std::stoi(flags["--position2d"]));
    if (flags.count("--laser"))
      options.laser_index = static_cast<uint16_t>(std::stoi(flags["--laser"]));
    if (flags.count("--player-timeout-ms"))
      options.player_timeout_ms = std::stoi(flags["--player-timeout-ms"]);
    if (flags.count("--log")) options.log_path = flags["--log"];
    if (flags.count("--player-reconnect-s")) {
      options.player_reconnect_s = std::stod(flags["--player-reconnect-s"]);
    }
    if (flags.count("--log-speed")) options.log_speed = std::stod(flags["--log-speed"]);
    if (flags.count("--max-unacked")) options.max_unacked = std::stoul(flags["--max-unacked"]);
    if (options.log_speed < 0.0 || options.max_unacked == 0 || options.player_reconnect_s < 0.0) {
      throw std::invalid_argument("range");
    }
    if (flags.count("--initial-pose") &&
        std::sscanf(flags["--initial-pose"].c_str(), "%lf,%lf,%lf", &options.initial_x,
                    &options.initial_y, &options.initial_theta) != 3) {
      throw std::invalid_argument("--initial-pose");
    }
  } catch (const std::exception&) {
    std::cerr << "rsp-player-bridge: bad --player, index, timeout, --initial-pose, --log-speed or "
                 "--max-unacked value\n";
    return 2;
  }
  if (flags.count("--config")) {
    const auto status = rsp::proto::LoadConfigFile(flags["--config"], &options.config);
    if (!status.ok()) {
      std::cerr << "rsp-player-bridge: " << status.message() << "\n";
      return 2;
    }
  }
  rsp::player::BridgeReport report;
  double next_print = 0.0, next_estimate = 0.0;
  std::mutex print_mutex;  // Progress (this thread) and estimates (the watcher's) both print.
  const auto on_progress = [&](const rsp::player::BridgeReport& r) {
    if (r.robot_seconds < next_print) return;
    next_print = r.robot_seconds + 30.0;
    std::lock_guard<std::mutex> lock(print_mutex);
    std::printf("rsp-player-bridge: robot t=%7.1f s, %llu odometry, %llu scans, %.1f KB sent\n",
                r.robot_seconds, static_cast<unsigned long long>(r.odometry),
                static_cast<unsigned long long>(r.scans), r.bytes_sent / 1e3);
    std::fflush(stdout);
  };
  // The session's estimate as it comes back, every 10 s of robot time.
  const auto on_estimate = [&](const rsp::player::BridgeEstimate& e) {
    if (e.robot_time < next_estimate) return;
    next_estimate = e.robot_time + 10.0;
    std::lock_guard<std::mutex> lock(print_mutex);
    std::printf(
        "rsp-player-bridge: estimate t=%7.1f s: pose (%.3f, %.3f, %.3f), %d landmarks "
        "(+%d tentative)\n",
        e.robot_time, e.pose.x, e.pose.y, e.pose.theta, e.confirmed_landmarks,
        e.tentative_landmarks);
    std::fflush(stdout);
  };
  const auto status = rsp::player::RunBridge(options, &report, on_progress, on_estimate);
  if (!status.ok()) {
    std::cerr << "rsp-player-bridge: " << status.message() << "\n";
    return 1;
  }
  std::printf(
      "rsp-player-bridge: Player %s -> session '%s' (%s): %llu odometry + %llu scans over "
      "%.1f s of robot time in %.2f s; %.1f KB sent (%.1f KB per robot second), %d "
      "reconnects (%d to Player), %llu rejected, %llu dropped by the Player server, %llu "
      "scans thinned\n",
      report.player_version.c_str(), report.session_id.c_str(),
      options.extract_on_robot ? "observations extracted on the robot" : "raw scans",
      static_cast<unsigned long long>(report.odometry),
      static_cast<unsigned long long>(report.scans), report.robot_seconds, report.wall_seconds,
      report.bytes_sent / 1e3,
      report.robot_seconds > 0 ? report.bytes_sent / 1e3 / report.robot_seconds : 0.0,
      report.reconnects, report.player_reconnects, static_cast<unsigned long long>(report.rejected),
      static_cast<unsigned long long>(report.player_dropped),
      static_cast<unsigned long long>(report.scans_thinned));
  std::printf("rsp-player-bridge: final estimate: pose (%.3f, %.3f, %.3f), %d landmarks\n",
              report.estimate.pose.x, report.estimate.pose.y, report.estimate.pose.theta,
              report.estimate.confirmed_landmarks);
  return 0;
}
