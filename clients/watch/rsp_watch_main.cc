// rsp-watch: follows one session's pose and map live, printing a line per update and/or
// recording every update as a JSON line.
#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <thread>

#include "clients/lib/rsp_client.h"

namespace {

constexpr char kUsage[] = R"(usage: rsp-watch --server HOST:PORT --session ID [options]
Attaches to a session and shows its live pose and landmark count: one line per update.

  --record FILE      also write every update (protobuf JSON, one per line)
  --every N          print every Nth update only (default 1); the last is always printed
  --pose-rate HZ     ask for pose-only updates at most this often (default 0: every step);
                     map changes always come at once
  --wait-seconds S   retry while the session does not exist yet, up to S seconds (default 0)
  --quiet            print only the summary at the end
  --help             this text
Ends at the session's final update (deleted, or the server stopping) or on error.
)";

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> flags = {
      {"--every", "1"}, {"--wait-seconds", "0"}, {"--pose-rate", "0"}};
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (arg == "--quiet") {
      flags[arg] = "1";
      continue;
    }
    if ((arg != "--server" && arg != "--session" && arg != "--record" && arg != "--every" &&
         arg != "--wait-seconds" && arg != "--pose-rate") || i + 1 >= argc) {
      std::cerr << "rsp-watch: bad argument '" << arg << "'\n" << kUsage;
      return 2;
    }
    flags[arg] = argv[++i];
  }
  if (!flags.count("--server") || !flags.count("--session")) {
    std::cerr << "rsp-watch: --server and --session are required\n" << kUsage;
    return 2;
  }
  int every = 1;
  double wait_seconds = 0.0, pose_rate = 0.0;
  try {
    every = std::max(1, std::stoi(flags["--every"]));
    wait_seconds = std::stod(flags["--wait-seconds"]);
    pose_rate = std::stod(flags["--pose-rate"]);
  } catch (const std::exception&) {
    std::cerr << "rsp-watch: --every, --wait-seconds and --pose-rate take numbers\n";
    return 2;
  }
  std::ofstream record;
  if (flags.count("--record")) {
    record.open(flags["--record"]);
    if (!record) {
      std::cerr << "rsp-watch: cannot write " << flags["--record"] << "\n";
      return 1;
    }
  }
  const bool quiet = flags.count("--quiet") > 0;
  auto channel = rsp::clients::MakeChannel(flags["--server"]);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_seconds);
  for (;;) {
    rsp::clients::MapWatcher watcher(channel, flags["--session"], pose_rate);
    auto print = [&](const rsp::clients::WatchedMap& map) {
      std::printf("t=%9.3f applied=%8llu pose=(%7.3f, %7.3f, %6.1f deg) landmarks=%zu conflated=%llu%s\n",
                  map.robot_time, static_cast<unsigned long long>(map.applied_messages),
                  map.pose.pose.x, map.pose.pose.y, map.pose.pose.theta * 180.0 / 3.14159265358979,
                  map.landmarks.size(), static_cast<unsigned long long>(map.conflated_updates),
                  map.final ? " final" : "");
      std::fflush(stdout);
    };
    const grpc::Status status = watcher.Run([&](const rsp::v1::Update& update,
                                                const rsp::clients::WatchedMap& map) {
      if (record) {
        std::string line;
        google::protobuf::util::MessageToJsonString(update, &line);
        record << line << "\n";
      }
      if (!quiet && (map.updates % every == 0 || map.final)) print(map);
    });
    if (status.error_code() == grpc::StatusCode::NOT_FOUND && watcher.map().updates == 0 &&
        std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    const auto& map = watcher.map();
    std::printf("rsp-watch: %lld updates, %zu landmarks, robot time %.3f s, %llu conflated%s\n",
                static_cast<long long>(map.updates), map.landmarks.size(), map.robot_time,
                static_cast<unsigned long long>(map.conflated_updates),
                record ? (", recorded to " + flags["--record"]).c_str() : "");
    if (!status.ok()) {
      std::cerr << "rsp-watch: " << status.error_message() << " (code " << status.error_code()
                << ")\n";
      return 1;
    }
    return 0;
  }
}
