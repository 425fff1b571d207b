// Recovery benchmark (not a test): how long a SIGKILLed rsp-server takes to get a long session
// back, and what durability keeps on disk. One session of Case Study One (361-beam laser),
// lapped until `--hours` of robot time, is streamed as fast as the server takes it into a
// server with --data-dir; the server is SIGKILLed (no closing snapshot) and restarted, once per
// --snapshot-every value. Prints the restore time (from exec to listening: every session is
// back before the port opens), the records replayed, and the bytes per robot hour.
//
//   recovery_bench [--hours 1] [--snapshot-every 20000,0] [--server PATH]
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "core/sim/simulator.h"
#include "proto/config_options.h"
#include "proto/conversion.h"

namespace {

namespace pb = rsp::v1;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

rsp::core::Scenario LongScenario() {
  auto scenario = rsp::core::CaseStudyOne();
  scenario.laser.beam_count = 361;
  scenario.laser.angular_resolution_rad = rsp::core::kPi / 360.0;
  scenario.laps = 1000;  // Cut at --hours.
  return scenario;
}

std::vector<pb::SensorMessage> Messages(const rsp::core::Scenario& scenario, double hours) {
  rsp::core::Simulator simulator(scenario, {}, 1);
  rsp::core::SimulationStep step;
  std::vector<pb::SensorMessage> messages;
  while (simulator.Next(&step) && step.time < 3600.0 * hours) {
    if (step.scan) messages.push_back(rsp::proto::ToProto(0, *step.scan));
    messages.push_back(rsp::proto::ToProto(0, step.odometry));
  }
  return messages;
}

struct Server {
  pid_t pid = -1;
  int port = 0;
};

Server StartServer(const std::string& path, const std::vector<std::string>& extra,
                   const std::string& log, double* seconds_to_listen) {
  const std::string port_file = log + ".port";
  std::remove(port_file.c_str());
  std::vector<std::string> args = {path, "--listen", "127.0.0.1:0", "--port-file", port_file};
  args.insert(args.end(), extra.begin(), extra.end());
  const auto start = Clock::now();
  Server server;
  std::fflush(stdout);  // Or the child inherits what is buffered and prints it again.
  server.pid = fork();
  if (server.pid == 0) {
    std::freopen(log.c_str(), "w", stderr);
    std::freopen(log.c_str(), "a", stdout);
    std::vector<char*> argv;
    for (auto& arg : args) argv.push_back(arg.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  for (int k = 0; k < 60000 && server.port == 0; ++k) {
    std::ifstream(port_file) >> server.port;
    if (server.port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  *seconds_to_listen = std::chrono::duration<double>(Clock::now() - start).count();
  return server;
}

uint64_t Bytes(const std::string& folder, const std::string& prefix) {
  uint64_t bytes = 0;
  std::error_code error;
  for (const auto& entry : fs::recursive_directory_iterator(folder, error)) {
    if (entry.is_regular_file() && entry.path().filename().string().rfind(prefix, 0) == 0) {
      bytes += entry.file_size();
    }
  }
  return bytes;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

int main(int argc, char** argv) {
  double hours = 1.0;
  std::string snapshot_list = "20000,0";
  std::string server_path = RSP_SERVER_PATH;
  CLI::App app("Restore time and stored bytes of a long durable session.", "recovery_bench");
  app.add_option("--hours", hours, "robot time of the session")->capture_default_str();
  app.add_option("--snapshot-every", snapshot_list, "comma-separated --snapshot-every values")
      ->capture_default_str();
  app.add_option("--server", server_path, "the rsp-server binary")->check(CLI::ExistingFile);
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  signal(SIGPIPE, SIG_IGN);
  const auto scenario = LongScenario();
  const std::vector<pb::SensorMessage> messages = Messages(scenario, hours);
  const double robot_hours = messages.back().time() / 3600.0;
  std::printf(
      "recovery_bench: one EKF session, Case Study One with a 361-beam laser, %zu "
      "messages over %.2f robot hours, --fsync batch, %u cores\n\n",
      messages.size(), robot_hours, std::thread::hardware_concurrency());
  std::printf("%14s %10s %12s %14s %14s %12s %12s %12s\n", "snapshot-every", "ingest s", "replayed",
              "restore s", "listen s", "journal MB", "snapshot MB", "MB/robot-h");
  std::stringstream list(snapshot_list);
  std::string item;
  while (std::getline(list, item, ',')) {
    const std::string dir = "/tmp/rsp_recovery_bench." + std::to_string(getpid());
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::vector<std::string> extra = {
        "--data-dir",       dir + "/data", "--fsync",     "batch",
        "--snapshot-every", item,          "--log-level", "info"};
    double listen_s = 0.0;
    Server server = StartServer(server_path, extra, dir + "/first.log", &listen_s);
    const std::string address = "127.0.0.1:" + std::to_string(server.port);
    rsp::clients::SlamClient client(rsp::clients::MakeChannel(address));
    pb::SessionConfig config;
    rsp::proto::ToProto(rsp::core::DefaultPipelineOptions(scenario), &config);
    pb::Session session;
    if (!client.CreateSession("long", config, scenario.initial_pose, &session).ok()) {
      std::fprintf(stderr, "CreateSession failed\n");
      return 1;
    }
    const auto ingest_start = Clock::now();
    {
      rsp::clients::StreamerOptions options;
      options.session_id = "long";
      rsp::clients::SensorStreamer streamer(rsp::clients::MakeChannel(address), options);
      for (const auto& message : messages) {
        if (!streamer.Send(message).ok()) return 1;
      }
      if (!streamer.Finish().ok()) return 1;
    }
    const double ingest_s = std::chrono::duration<double>(Clock::now() - ingest_start).count();
    std::this_thread::sleep_for(std::chrono::seconds(1));  // Background snapshot writes land.
    kill(server.pid, SIGKILL);
    waitpid(server.pid, nullptr, 0);
    const uint64_t journal = Bytes(dir + "/data", "journal-");
    const uint64_t snapshot = Bytes(dir + "/data", "snapshot-");

    server = StartServer(server_path, extra, dir + "/restart.log", &listen_s);
    const std::string log = ReadAll(dir + "/restart.log");
    std::smatch restored;
    const bool found = std::regex_search(
        log, restored, std::regex("1 sessions restored from (\\d+) journal records in ([0-9.]+)"));
    kill(server.pid, SIGKILL);
    waitpid(server.pid, nullptr, 0);
    // Bytes per robot hour: what the journal takes for the whole run (no snapshots: nothing
    // pruned), else what is kept on disk at the end.
    const double kept = (item == "0" ? journal : journal + snapshot) / 1e6 / robot_hours;
    std::printf("%14s %10.1f %12s %14s %14.3f %12.1f %12.2f %12.1f\n", item.c_str(), ingest_s,
                found ? restored[1].str().c_str() : "?", found ? restored[2].str().c_str() : "?",
                listen_s, journal / 1e6, snapshot / 1e6, kept);
    std::fflush(stdout);
    fs::remove_all(dir);
  }
  return 0;
}
