// rsp-watch: follows one session's pose and map live, printing a line per update and/or
// recording every update as a JSON line.
#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "proto/conversion.h"

int main(int argc, char** argv) {
  std::string server, session, record_path;
  int every = 1;
  double wait_seconds = 0.0, pose_rate = 0.0, update_rate = 0.0, max_outage_s = 600.0;
  bool quiet = false;
  CLI::App app(
      "Attaches to a session and shows its live pose and landmark count: one line per update. "
      "Ends when the session is deleted or on error; a restarting server or a cut link is "
      "watched through (--max-outage-s).",
      "rsp-watch");
  app.add_option("--server", server, "rsp-server address")
      ->required()
      ->check(rsp::common::kHostPort);
  app.add_option("--session", session, "session id")->required();
  app.add_option("--record", record_path,
                 "also write every update (protobuf JSON, one per line) to FILE");
  app.add_option("--every", every, "print every Nth update only; the last is always printed")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--pose-rate", pose_rate,
                 "ask for pose-only updates at most this often (0: every step); map changes "
                 "always come at once")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--update-rate", update_rate,
                 "ask for at most this many updates per second of wall time, each carrying "
                 "every change since the last (0: no limit)")
      ->check(CLI::Range(0.0, rsp::proto::kMaxWatchUpdateRateHz))
      ->capture_default_str();
  app.add_option("--wait-seconds", wait_seconds,
                 "retry while the session does not exist yet, up to S seconds")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--max-outage-s", max_outage_s,
                 "watch again after a break (a restarting server, a cut link) for up to S "
                 "seconds per outage, from a fresh snapshot; 0: end at the first break")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_flag("--quiet", quiet, "print only the summary at the end");
  rsp::clients::ChannelSecurity security;
  if (const int exit_code =
          rsp::clients::ParseClientCommandLine(&app, argc, argv, &security, {&server}, "rsp-watch");
      exit_code >= 0) {
    return exit_code;
  }
  std::ofstream record;
  if (!record_path.empty()) {
    record.open(record_path);
    if (!record) {
      std::cerr << "rsp-watch: cannot write " << record_path << "\n";
      return 1;
    }
  }
  auto channel = rsp::clients::MakeChannel(server);
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_seconds);
  for (;;) {
    rsp::clients::MapWatcher watcher(channel, session, pose_rate);
    watcher.ReconnectFor(std::chrono::milliseconds(static_cast<int64_t>(max_outage_s * 1e3)));
    watcher.LimitUpdateRate(update_rate);
    // The consistency monitor's state: Watch sends it in the snapshot and when it changes.
    std::string health = "unknown";
    bool team = false;  // A team session: each line names its robot.
    auto print = [&](const rsp::v1::Update& update, const rsp::clients::WatchedMap& map) {
      team = team || update.robots_size() > 0 || update.robot_id() > 0;
      if (team) std::printf("robot=%u ", update.robot_id());
      std::printf(
          "t=%9.3f applied=%8llu pose=(%7.3f, %7.3f, %6.1f deg) landmarks=%zu conflated=%llu%s\n",
          map.robot_time, static_cast<unsigned long long>(map.applied_messages), map.pose.pose.x,
          map.pose.pose.y, map.pose.pose.theta * 180.0 / 3.14159265358979, map.landmarks.size(),
          static_cast<unsigned long long>(map.conflated_updates), map.final ? " final" : "");
      std::fflush(stdout);
    };
    const grpc::Status status =
        watcher.Run([&](const rsp::v1::Update& update, const rsp::clients::WatchedMap& map) {
          if (record) {
            std::string line;
            google::protobuf::util::MessageToJsonString(update, &line);
            record << line << "\n";
          }
          if (update.has_consistency()) {
            const auto& c = update.consistency();
            health = rsp::v1::HealthState_Name(c.state()).substr(std::string("HEALTH_").size());
            if (!quiet) {
              std::printf("t=%9.3f health %s: %s\n", update.robot_time(), health.c_str(),
                          c.reason().c_str());
            }
          }
          if (!quiet && (map.updates % every == 0 || map.final)) print(update, map);
        });
    if (status.error_code() == grpc::StatusCode::NOT_FOUND && watcher.map().updates == 0 &&
        std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    const auto& map = watcher.map();
    std::printf(
        "rsp-watch: %lld updates, %zu landmarks, robot time %.3f s, %llu conflated, "
        "%d reconnects, health %s%s\n",
        static_cast<long long>(map.updates), map.landmarks.size(), map.robot_time,
        static_cast<unsigned long long>(map.conflated_updates), watcher.reconnects(),
        health.c_str(), record ? (", recorded to " + record_path).c_str() : "");
    if (!status.ok()) {
      std::cerr << "rsp-watch: " << status.error_message() << " (code " << status.error_code()
                << ")\n";
      return 1;
    }
    return 0;
  }
}
