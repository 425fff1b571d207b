// Load benchmark (not a test): N concurrent real-time sessions, each fed 100 Hz odometry and
// 10 Hz 361-beam scans by its own client stream and watched by M watchers, against a separate
// rsp-server process. Prints, per configuration, whether the sessions keep real time, the
// latency from sending a message to a watcher seeing its effect, and the server's CPU.
//
//   load_bench [--sessions 1,10,50,100] [--watchers 1] [--seconds 10] [--pose-rate 0]
//              [--server PATH]
// --pose-rate: the watchers' max_pose_rate_hz (0: every step; map changes always at once).
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "core/eval/experiment.h"
#include "server/api/conversion.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace pb = rsp::v1;

struct Stream {
  std::vector<pb::SensorMessage> messages;
  std::vector<double> robot_time_of_update;  // Per message: robot time of the update it causes.
  std::vector<bool> is_scan;
};

// Case Study One with a 361-beam laser (0.5 deg), as the load the issue names.
rsp::core::sim::Scenario LoadScenario() {
  auto scenario = rsp::core::sim::CaseStudyOne();
  scenario.laser.beam_count = 361;
  scenario.laser.angular_resolution_rad = rsp::core::kPi / 360.0;
  return scenario;
}

Stream MakeStream(double seconds) {
  rsp::core::sim::Simulator simulator(LoadScenario(), {}, 1);
  rsp::core::sim::SimulationStep step;
  Stream stream;
  while (simulator.Next(&step) && step.time < seconds) {
    // A scan is applied when the odometry after it arrives, in the update stamped with that
    // odometry's time.
    if (step.scan) {
      stream.messages.push_back(rsp::api::ToProto(0, *step.scan));
      stream.robot_time_of_update.push_back(step.time);
      stream.is_scan.push_back(true);
    }
    stream.messages.push_back(rsp::api::ToProto(0, step.odometry));
    stream.robot_time_of_update.push_back(step.time);
    stream.is_scan.push_back(false);
  }
  return stream;
}

double ProcessCpuSeconds(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(stat, line);
  std::istringstream fields(line.substr(line.rfind(')') + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int k = 3; k <= 15 && fields >> field; ++k) {
    if (k == 14) utime = std::stod(field);
    if (k == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double SelfCpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         1e-6 * (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(p * (values.size() - 1) + 0.5))];
}

struct Row {
  int sessions, watchers;
  double input_rate, update_rate;
  double input_p50, input_p99, scan_p50, scan_p99;
  double cpu_percent, cpu_ms_per_session_s, client_cpu_percent;
  double max_lag_s;
  uint64_t conflated;
  bool keeps_up;
};

Row Run(const std::string& server_path, int sessions, int watchers, double pose_rate,
        double seconds, const Stream& stream) {
  const std::string port_file = "/tmp/rsp_load_bench." + std::to_string(getpid()) + ".port";
  std::remove(port_file.c_str());
  const pid_t server = fork();
  if (server == 0) {
    execl(server_path.c_str(), server_path.c_str(), "--listen", "127.0.0.1:0", "--port-file",
          port_file.c_str(), "--log-level", "warn", "--max-sessions", "1000", nullptr);
    _exit(127);
  }
  std::string port;
  for (int k = 0; k < 200 && port.empty(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    std::ifstream(port_file) >> port;
  }
  const std::string address = "127.0.0.1:" + port;
  auto channel = rsp::clients::MakeChannel(address);
  auto stub = pb::SlamService::NewStub(channel);
  const auto options = rsp::core::DefaultPipelineOptions(LoadScenario());
  for (int s = 0; s < sessions; ++s) {
    pb::CreateSessionRequest request;
    request.set_session_id("load-" + std::to_string(s));
    rsp::api::ToProto(options, request.mutable_config());
    request.mutable_initial_pose()->set_x(0.5);
    request.mutable_initial_pose()->set_y(0.5);
    grpc::ClientContext context;
    pb::Session response;
    if (!stub->CreateSession(&context, request, &response).ok()) std::fprintf(stderr, "create failed\n");
  }

  // Send times per session and message; watchers turn them into latencies.
  std::vector<std::vector<Clock::time_point>> sent(sessions,
                                                   std::vector<Clock::time_point>(stream.messages.size()));
  // Robot time of an update -> the message that caused it: a scan when the server extrapolates
  // to the scan's time, else the odometry (which then also carries the scan before it).
  std::map<double, size_t> message_at;
  for (size_t k = 0; k < stream.messages.size(); ++k) message_at[stream.messages[k].time()] = k;
  std::vector<std::atomic<size_t>> progress(sessions);
  std::mutex latency_mutex;
  std::vector<double> input_latency, scan_latency;
  std::atomic<uint64_t> updates{0}, conflated{0};
  double max_lag_s = 0.0;

  std::vector<std::unique_ptr<rsp::clients::MapWatcher>> watcher_objects;
  std::vector<std::thread> watcher_threads;
  for (int s = 0; s < sessions; ++s) {
    for (int w = 0; w < watchers; ++w) {
      watcher_objects.push_back(
          std::make_unique<rsp::clients::MapWatcher>(channel, "load-" + std::to_string(s), pose_rate));
      auto* watcher = watcher_objects.back().get();
      watcher_threads.emplace_back([&, watcher, s, w] {
        std::vector<double> local_input, local_scan;
        size_t scan_seen = SIZE_MAX;
        watcher->Run([&](const pb::Update& update, const rsp::clients::WatchedMap& map) {
          const auto now = Clock::now();
          updates++;
          const auto it = message_at.find(map.robot_time);
          if (update.snapshot() || it == message_at.end()) return;
          const size_t k = it->second;
          if (progress[s].load() <= k) return;
          auto since = [&](size_t m) {
            return std::chrono::duration<double, std::milli>(now - sent[s][m]).count();
          };
          local_input.push_back(since(k));
          if (stream.is_scan[k]) {
            local_scan.push_back(since(k));
            scan_seen = k;
          } else if (k > 0 && stream.is_scan[k - 1] && scan_seen != k - 1) {
            local_scan.push_back(since(k - 1));  // Interpolating: applied with this odometry.
          }
          if (w == 0) conflated = std::max<uint64_t>(conflated, map.conflated_updates);
        });
        std::lock_guard<std::mutex> lock(latency_mutex);
        input_latency.insert(input_latency.end(), local_input.begin(), local_input.end());
        scan_latency.insert(scan_latency.end(), local_scan.begin(), local_scan.end());
      });
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // Watchers attached.

  const double cpu_before = ProcessCpuSeconds(server);
  const double client_cpu_before = SelfCpuSeconds();
  const auto start = Clock::now() + std::chrono::milliseconds(100);
  std::vector<std::thread> robots;
  for (int s = 0; s < sessions; ++s) {
    robots.emplace_back([&, s] {
      rsp::clients::SensorStreamer streamer(channel, {"load-" + std::to_string(s), "robot"});
      // Sessions start staggered over one odometry period, as independent robots would.
      const auto offset = std::chrono::microseconds(10000 * s / std::max(1, sessions));
      for (size_t k = 0; k < stream.messages.size(); ++k) {
        const double t = stream.messages[k].time();
        if (t > seconds) break;
        std::this_thread::sleep_until(start + offset + std::chrono::duration_cast<Clock::duration>(
                                                           std::chrono::duration<double>(t)));
        sent[s][k] = Clock::now();
        progress[s] = k + 1;
        streamer.Send(stream.messages[k]);
      }
      streamer.Finish();
    });
  }
  for (auto& robot : robots) robot.join();
  const auto stop = Clock::now();
  const double wall = std::chrono::duration<double>(stop - start).count();
  const double cpu = ProcessCpuSeconds(server) - cpu_before;
  const double client_cpu = SelfCpuSeconds() - client_cpu_before;

  // Lag: how long after its last send each session's applied count caught up.
  for (int s = 0; s < sessions; ++s) {
    for (;;) {
      grpc::ClientContext context;
      pb::GetPoseRequest request;
      request.set_session_id("load-" + std::to_string(s));
      pb::PoseResponse pose;
      stub->GetPose(&context, request, &pose);
      if (pose.applied_messages() >= progress[s].load()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    max_lag_s = std::max(max_lag_s, std::chrono::duration<double>(Clock::now() - stop).count());
  }
  kill(server, SIGTERM);  // Graceful stop: watchers get their final update and end.
  for (auto& thread : watcher_threads) thread.join();
  waitpid(server, nullptr, 0);

  Row row{};
  row.sessions = sessions;
  row.watchers = watchers;
  size_t messages = 0;
  for (int s = 0; s < sessions; ++s) messages += progress[s];
  row.input_rate = messages / wall;
  row.update_rate = updates / wall;
  row.input_p50 = Percentile(input_latency, 0.5);
  row.input_p99 = Percentile(input_latency, 0.99);
  row.scan_p50 = Percentile(scan_latency, 0.5);
  row.scan_p99 = Percentile(scan_latency, 0.99);
  row.cpu_percent = 100.0 * cpu / wall;
  row.cpu_ms_per_session_s = 1000.0 * cpu / wall / sessions;
  row.client_cpu_percent = 100.0 * client_cpu / wall;
  row.max_lag_s = max_lag_s;
  row.conflated = conflated;
  row.keeps_up = row.max_lag_s < 0.1 && row.input_p99 < 100.0;
  return row;
}

std::vector<int> ParseList(const std::string& text) {
  std::vector<int> values;
  std::stringstream list(text);
  std::string item;
  while (std::getline(list, item, ',')) values.push_back(std::stoi(item));
  return values;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> session_counts = {1, 10, 50, 100};
  int watchers = 1;
  double seconds = 10.0;
  double pose_rate = 0.0;
  std::string server_path = RSP_SERVER_PATH;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--sessions") session_counts = ParseList(value);
    else if (flag == "--watchers") watchers = std::stoi(value);
    else if (flag == "--seconds") seconds = std::stod(value);
    else if (flag == "--pose-rate") pose_rate = std::stod(value);
    else if (flag == "--server") server_path = value;
  }
  signal(SIGPIPE, SIG_IGN);
  const Stream stream = MakeStream(seconds + 1.0);
  std::printf("load_bench: %.0f s per run, 100 Hz odometry + 10 Hz 361-beam scans per session, "
              "%d watcher(s) per session at max_pose_rate_hz %g, server %s, %u cores\n",
              seconds, watchers, pose_rate, server_path.c_str(), std::thread::hardware_concurrency());
  std::printf("latency: from sending a message to a watcher receiving the update it caused "
              "(with scan_timing INTERPOLATE a scan also waits for the next odometry, 5.8 ms here)."
              "\n\n");
  std::printf("%8s %8s %10s %10s %10s %10s %10s %10s %8s %12s %10s %8s %10s %6s\n", "sessions",
              "watchers", "msgs/s in", "upd/s out", "in p50 ms", "in p99 ms", "scan p50",
              "scan p99", "srv cpu%", "cpu ms/ses/s", "client cpu%", "lag s", "conflated", "keeps");
  for (const int sessions : session_counts) {
    const Row r = Run(server_path, sessions, watchers, pose_rate, seconds, stream);
    std::printf("%8d %8d %10.0f %10.0f %10.2f %10.2f %10.2f %10.2f %8.1f %12.2f %10.1f %8.3f %10llu %6s\n",
                r.sessions, r.watchers, r.input_rate, r.update_rate, r.input_p50, r.input_p99,
                r.scan_p50, r.scan_p99, r.cpu_percent, r.cpu_ms_per_session_s,
                r.client_cpu_percent, r.max_lag_s,
                static_cast<unsigned long long>(r.conflated), r.keeps_up ? "yes" : "NO");
    std::fflush(stdout);
  }
  return 0;
}
