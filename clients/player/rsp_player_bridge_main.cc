// rsp-player-bridge: the robot-side client. Reads position2d and laser from a Player server and
// streams them into an rsp-server session.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <string>

#include "clients/lib/channel_security.h"
#include "clients/lib/rsp_client.h"
#include "clients/player/bridge.h"
#include "common/command_line.h"
#include "proto/config_file.h"

namespace {

// --follow's file: this header, then the latest estimate on one line. The file is replaced
// whole (written beside it, then renamed), so a reader never sees half a line.
constexpr char kFollowHeader[] =
    "# rsp-player-bridge follow: robot_time x y theta sigma_x sigma_y sigma_theta own_frame";

std::string FollowLine(const rsp::clients::BridgeEstimate& e) {
  char line[256];
  std::snprintf(line, sizeof(line), "%.3f %.4f %.4f %.5f %.4f %.4f %.5f %d", e.robot_time, e.pose.x,
                e.pose.y, e.pose.theta, e.sigma.x(), e.sigma.y(), e.sigma.z(), e.own_frame ? 1 : 0);
  return line;
}

// A path --follow may write: new, or a file it wrote before (never someone else's data).
bool MayFollowInto(const std::string& path) {
  if (!std::filesystem::exists(path)) return true;
  std::ifstream in(path);
  std::string first;
  std::getline(in, first);
  return first == kFollowHeader;
}

bool WriteFollowFile(const std::string& path, const rsp::clients::BridgeEstimate& e) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::trunc);
    out << kFollowHeader << "\n" << FollowLine(e) << "\n";
    if (!out.flush()) return false;
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  return !error;
}

}  // namespace

int main(int argc, char** argv) {
  rsp::clients::BridgeOptions options;
  std::string player = "127.0.0.1:6665", mode = "pull", config_file, initial_pose, team_file,
              follow;
  double time_base = 0.0;
  bool attach = false;
  CLI::App app(
      "Subscribes to position2d and laser on a Player 2.x/3.x server (or reads a Player log "
      "file) and streams odometry and raw scans, with the Player timestamps, into an rsp-server "
      "session until the Player side (or the log) ends. On a link slower than the data, odometry "
      "is always sent and scans are thinned (every 2nd above half of --max-unacked waiting, "
      "every 4th above three quarters, none at the limit); the summary counts them. Exit codes: 0 "
      "the Player server closed the link or the log ended, 1 a failure, 2 a bad command line, 3 "
      "Player lost data (an OVERFLOW, or gaps in its timestamps or scan ids), 4 the Player server "
      "went silent (a hang, or a readlog replay's "
      "end), 5 the server rejected every scan.",
      "rsp-player-bridge");
  app.add_option("--server", options.server, "rsp-server address")
      ->required()
      ->check(rsp::common::kHostPort);
  app.add_option("--session", options.session_id, "session id")->required();
  app.add_option("--player", player, "Player server")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  app.add_option("--position2d", options.position2d_index, "position2d index")
      ->capture_default_str();
  app.add_option("--laser", options.laser_index, "laser index")->capture_default_str();
  app.add_flag("--ranger", options.ranger, "read the laser through Player 3's ranger interface");
  app.add_option("--mode", mode, "Player data mode")
      ->check(CLI::IsMember({"pull", "push"}))
      ->capture_default_str();
  app.add_option("--config", config_file, "create the session from this config (text or .json)")
      ->check(CLI::ExistingFile);
  app.add_flag("--attach", attach, "stream into an existing session instead of creating one");
  app.add_flag("--extract", options.extract_on_robot,
               "bandwidth mode: extract features here (with the session's config) and send "
               "range-bearing observations instead of raw scans");
  app.add_option("--initial-pose", initial_pose,
                 "X,Y,THETA: the robot's start pose for a created session, or with --join in the "
                 "team's frame (default 0,0,0)");
  app.add_option("--player-timeout-ms", options.player_timeout_ms,
                 "a silent Player link longer than this is lost")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--player-reconnect-s", options.player_reconnect_s,
                 "a lost Player link is retried this long (backoff 0.1-1 s), then the run ends "
                 "(0: the first loss ends it)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--log", options.log_path,
                 "replay this Player writelog 0.3.0 file instead of a Player server")
      ->check(CLI::ExistingFile);
  app.add_option("--log-speed", options.log_speed,
                 "log replay at X times the recorded rate; 0: as fast as the server acknowledges")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_flag("--allow-loss", options.allow_loss,
               "exit 0 even when the Player server lost data for the bridge (an OVERFLOW, or "
               "gaps in its data); without it such a run exits 3");
  app.add_option("--max-reconnects", options.max_reconnects,
                 "reconnect attempts to rsp-server within one outage before giving up")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--max-unacked", options.max_unacked,
                 "messages held for the server until acknowledged")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--batch-ms", options.batch_ms,
                 "send the inputs in batches spanning at most this many ms (the odometry since "
                 "the last scan, and the scan); 0: each input alone")
      ->check(CLI::Range(0, static_cast<int>(rsp::clients::kMaxBatchMs.count())))
      ->capture_default_str();
  app.add_option("--robot-id", options.robot_id,
                 "this robot's id in a team session (its index in the team's robots)")
      ->capture_default_str();
  app.add_option("--team-config", team_file,
                 "a TeamConfig in protobuf text (the robots' starts, the team's options): the "
                 "session hosts that team; the first bridge creates it, the others stream into it")
      ->check(CLI::ExistingFile);
  app.add_flag("--join", options.join,
               "join the running team session --session as --robot-id (its next id), starting "
               "at --initial-pose in the team's frame; a robot already in it streams on");
  app.add_flag("--unknown-start", options.join_unknown_start,
               "with --join: the team is not told where the robot starts (it maps alone from "
               "--initial-pose in a frame of its own until its map is found in the team's)");
  auto* time_base_option =
      app.add_option("--time-base", time_base,
                     "robot time is the Player timestamp less this, s (default: its first whole "
                     "second); a team's bridges give the same base, e.g. 0");
  app.add_option("--follow", follow,
                 "this robot's estimate as the session has it, as it comes back: '-' prints "
                 "each, a path gets the latest (a header line, then 'robot_time x y theta "
                 "sigma_x sigma_y sigma_theta own_frame'), replaced whole each time");
  rsp::clients::ChannelSecurity security;
  if (const int exit_code = rsp::clients::ParseClientCommandLine(
          &app, argc, argv, &security, {&options.server}, "rsp-player-bridge");
      exit_code >= 0) {
    return exit_code;
  }
  options.create_session = !attach;
  if (options.join_unknown_start && !options.join) {
    std::cerr << "rsp-player-bridge: --unknown-start needs --join\n";
    return 2;
  }
  options.pull = mode == "pull";
  options.player_host = player.substr(0, player.rfind(':'));
  options.player_port = static_cast<uint16_t>(std::stoi(player.substr(player.rfind(':') + 1)));
  if (!initial_pose.empty()) {
    char end = 0;
    if (std::sscanf(initial_pose.c_str(), "%lf,%lf,%lf%c", &options.initial_x, &options.initial_y,
                    &options.initial_theta, &end) != 3) {
      std::cerr << "rsp-player-bridge: --initial-pose takes X,Y,THETA, got '" << initial_pose
                << "'\n";
      return 2;
    }
  }
  if (time_base_option->count() > 0) options.time_base = time_base;
  if (!team_file.empty()) {
    rsp::v1::TeamConfig team;
    if (const auto status = rsp::proto::LoadTeamConfigFile(team_file, &team); !status.ok()) {
      std::cerr << "rsp-player-bridge: " << status.message() << "\n";
      return 2;
    }
    options.team = team;
  }
  if (!follow.empty() && follow != "-" && !MayFollowInto(follow)) {
    std::cerr << "rsp-player-bridge: --follow " << follow
              << " exists and is not a file the bridge wrote: not overwritten\n";
    return 2;
  }
  if (!config_file.empty()) {
    const auto status = rsp::proto::LoadConfigFile(config_file, &options.config);
    if (!status.ok()) {
      std::cerr << "rsp-player-bridge: " << status.message() << "\n";
      return 2;
    }
  }
  rsp::clients::BridgeReport report;
  double next_print = 0.0, next_estimate = 0.0;
  std::mutex print_mutex;  // Progress (this thread) and estimates (the watcher's) both print.
  const auto on_progress = [&](const rsp::clients::BridgeReport& r) {
    if (r.robot_seconds < next_print) return;
    next_print = r.robot_seconds + 30.0;
    std::lock_guard<std::mutex> lock(print_mutex);
    std::printf("rsp-player-bridge: robot t=%7.1f s, %llu odometry, %llu scans, %.1f KB sent\n",
                r.robot_seconds, static_cast<unsigned long long>(r.odometry),
                static_cast<unsigned long long>(r.scans), r.bytes_sent / 1e3);
    std::fflush(stdout);
  };
  // The session's estimate as it comes back: every 10 s of robot time, and each one to --follow.
  bool follow_failed = false;
  const auto on_estimate = [&](const rsp::clients::BridgeEstimate& e) {
    if (follow == "-") {
      std::lock_guard<std::mutex> lock(print_mutex);
      std::printf("rsp-player-bridge: follow %s\n", FollowLine(e).c_str());
      std::fflush(stdout);
    } else if (!follow.empty() && !WriteFollowFile(follow, e) && !follow_failed) {
      follow_failed = true;  // Said once; the run goes on.
      std::fprintf(stderr, "rsp-player-bridge: cannot write --follow %s\n", follow.c_str());
    }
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
  const auto status = rsp::clients::RunBridge(options, &report, on_progress, on_estimate);
  const bool lost_data = status.code() == rsp::core::StatusCode::kDataLoss;
  // The summary always: a run that gave up says how far it got.
  std::printf(
      "rsp-player-bridge: Player %s -> session '%s' (%s): %llu odometry + %llu scans over "
      "%.1f s of robot time in %.2f s; %.1f KB sent (%.1f KB per robot second), %d "
      "reconnects (%d to Player), %llu rejected, %llu missing from Player (%llu overflow "
      "rounds), %llu scans thinned\n",
      report.player_version.c_str(), report.session_id.c_str(),
      options.extract_on_robot ? "observations extracted on the robot" : "raw scans",
      static_cast<unsigned long long>(report.odometry),
      static_cast<unsigned long long>(report.scans), report.robot_seconds, report.wall_seconds,
      report.bytes_sent / 1e3,
      report.robot_seconds > 0 ? report.bytes_sent / 1e3 / report.robot_seconds : 0.0,
      report.reconnects, report.player_reconnects, static_cast<unsigned long long>(report.rejected),
      static_cast<unsigned long long>(report.odometry_missing + report.scans_missing),
      static_cast<unsigned long long>(report.player_overflows),
      static_cast<unsigned long long>(report.scans_thinned));
  std::printf("rsp-player-bridge: final estimate: pose (%.3f, %.3f, %.3f), %d landmarks\n",
              report.estimate.pose.x, report.estimate.pose.y, report.estimate.pose.theta,
              report.estimate.confirmed_landmarks);
  if (report.rejected > 0) {
    std::fprintf(stderr, "rsp-player-bridge: %llu messages rejected by the server; the first: %s\n",
                 static_cast<unsigned long long>(report.rejected), report.first_rejection.c_str());
  }
  // Every scan refused (a laser that does not match the config, say): no map was made.
  const uint64_t scans_sent = report.scans - report.scans_thinned - report.scans_rejected_locally;
  const bool none_applied = scans_sent > 0 && report.scans_rejected >= scans_sent;
  if (none_applied) {
    std::fprintf(stderr, "rsp-player-bridge: NO SCAN APPLIED: the server rejected all %llu scans\n",
                 static_cast<unsigned long long>(scans_sent));
  }
  const bool silent = report.end == rsp::clients::BridgeEnd::kPlayerSilent;
  if (silent) {
    std::fprintf(stderr,
                 "rsp-player-bridge: the run ended on a silent Player server (%s): a hung robot, "
                 "or the end of a readlog replay (exit 4)\n",
                 report.end_reason.c_str());
  }
  if (report.player_lost_data()) {  // Last, where it is seen.
    std::fprintf(stderr, "rsp-player-bridge: DATA LOST: %s\n",
                 lost_data
                     ? status.message().c_str()
                     : (rsp::clients::DescribePlayerLoss(report) + " (--allow-loss)").c_str());
  }
  if (!status.ok() && !lost_data) {
    std::cerr << "rsp-player-bridge: " << status.message() << "\n";
    return 1;
  }
  if (follow_failed) {
    std::fprintf(stderr, "rsp-player-bridge: the estimate could not be written to %s\n",
                 follow.c_str());
    return 1;
  }
  if (lost_data) return 3;
  if (none_applied) return 5;
  return silent ? 4 : 0;
}
