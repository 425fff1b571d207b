// Load benchmark (not a test): N concurrent real-time sessions, each fed 100 Hz odometry and
// 10 Hz 361-beam scans by its own client stream and watched by M watchers, against a separate
// rsp-server process. Prints, per configuration, whether the sessions keep real time, the
// latency from sending a message to a watcher seeing its effect, and the server's CPU.
//
//   load_bench [--sessions 1,10,50,100] [--watchers 1] [--seconds 10] [--pose-rate 0]
//              [--phase-ms 100] [--durability none] [--transport plaintext] [--batch-ms 0,100]
//              [--watch-rate 0] [--idle-seconds 0] [--server PATH]
// --idle-seconds: before each run its sessions, created and not yet fed or watched, idle this
//   long; a "# idle:" line gives their resident memory each and the server's CPU meanwhile.
// --batch-ms: comma-separated batch spans, side by side: 0 sends every input alone (an old
//   client), 100 the odometry since the last scan with the scan in one message (the default of
//   SensorStreamer and the bridge).
// --pose-rate: the watchers' max_pose_rate_hz (0: every step; map changes always at once).
// --watch-rate: comma-separated max_update_rate_hz of the watchers (updates per second of wall
//   time, map changes merged in; 0: no limit), side by side.
// --phase-ms: the robots start at phases spread evenly over this many ms. 100 (one scan period)
//   is independent robots; 10 (one odometry period) lines up every robot's scans within 10 ms,
//   a burst of N scans every 100 ms: the worst case.
// --durability: comma-separated: none (no --data-dir) or an --fsync policy (always, batch,
//   never; batch:MS with an --fsync-interval-ms) with a fresh --data-dir; each session count runs
//   once per entry, side by side. The data directory's size after the run gives the bytes kept per
//   robot hour.
// --transport: comma-separated: plaintext, or tls (TLS with a test CA from scripts/make-certs.sh,
//   and every call authenticated by a bearer token against a principals file, as deployed);
//   each runs side by side with the others.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "proto/config_options.h"
#include "proto/conversion.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace pb = rsp::v1;

struct Stream {
  std::vector<pb::SensorMessage> messages;
  std::vector<bool> is_scan;
};

// Case Study One with a 361-beam laser (0.5 deg), as the load the issue names.
rsp::core::Scenario LoadScenario() {
  auto scenario = rsp::core::CaseStudyOne();
  scenario.laser.beam_count = 361;
  scenario.laser.angular_resolution_rad = rsp::core::kPi / 360.0;
  return scenario;
}

Stream MakeStream(double seconds) {
  rsp::core::Simulator simulator(LoadScenario(), {}, 1);
  rsp::core::SimulationStep step;
  Stream stream;
  while (simulator.Next(&step) && step.time < seconds) {
    if (step.scan) {
      stream.messages.push_back(rsp::proto::ToProto(0, *step.scan));
      stream.is_scan.push_back(true);
    }
    stream.messages.push_back(rsp::proto::ToProto(0, step.odometry));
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

double ResidentMegabytes(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return 0.0;
}

double SelfCpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         1e-6 * (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return std::nan("");  // Printed as nan: nothing was measured.
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(p * (values.size() - 1) + 0.5))];
}

struct Row {
  std::string transport;
  std::string durability;
  int batch_ms;
  double watch_rate;
  double mb_per_robot_hour;
  int sessions, watchers;
  double input_rate, update_rate;
  double input_p50, input_p99, scan_p50, scan_p99, scan_p999;
  double cpu_percent, cpu_percent_per_robot, client_cpu_percent;
  double max_lag_s;
  uint64_t conflated;
  bool keeps_up;
};

// The test CA's folder (made once per process), for --transport tls.
const std::string& CertificateDir() {
  static const std::string dir = [] {
    const std::string path = "/tmp/rsp_load_bench." + std::to_string(getpid()) + ".tls";
    if (std::system((std::string(RSP_MAKE_CERTS) + " " + path + " > /dev/null").c_str()) != 0) {
      std::fprintf(stderr, "load_bench: %s failed\n", RSP_MAKE_CERTS);
      std::exit(1);
    }
    return path;
  }();
  return dir;
}

Row Run(const std::string& server_path, const std::string& transport, const std::string& durability,
        int batch_ms, int sessions, int watchers, double pose_rate, double watch_rate,
        double phase_ms, double seconds, double idle_seconds, const Stream& stream) {
  const std::string port_file = "/tmp/rsp_load_bench." + std::to_string(getpid()) + ".port";
  const std::string data_dir = "/tmp/rsp_load_bench." + std::to_string(getpid()) + ".data";
  std::remove(port_file.c_str());
  std::filesystem::remove_all(data_dir);
  // Each session reserves its worst case from the memory budget (a full queue, a full
  // trajectory: 77 MiB at the defaults, so 235 sessions fill this machine's budget); a fleet
  // server bounds both: 512 queued inputs (5 s of a robot), 100,000 poses (15 minutes).
  std::vector<std::string> args = {
      server_path, "--listen",    "127.0.0.1:0", "--port-file",
      port_file,   "--log-level", "warn",        "--max-sessions",
      "1000",      "--queue",     "512",         "--max-trajectory-poses",
      "100000"};
  rsp::clients::ChannelCredentials credentials;
  if (transport == "tls") {
    const std::string& tls = CertificateDir();
    args.insert(args.end(), {"--tls-cert", tls + "/server.pem", "--tls-key", tls + "/server.key",
                             "--principals", tls + "/principals.json"});
    rsp::clients::ChannelSecurity security;
    security.ca_file = tls + "/ca.pem";
    security.token_file = tls + "/writer.token";
    const auto loaded = rsp::clients::LoadChannelCredentials(security, {}, &credentials);
    if (!loaded.ok()) std::fprintf(stderr, "load_bench: %s\n", loaded.message().c_str());
  }
  if (durability != "none") {
    // "batch:20": the batch policy with a 20 ms group commit.
    const size_t colon = durability.find(':');
    args.insert(args.end(), {"--data-dir", data_dir, "--fsync", durability.substr(0, colon)});
    if (colon != std::string::npos) {
      args.insert(args.end(), {"--fsync-interval-ms", durability.substr(colon + 1)});
    }
  }
  const pid_t server = fork();
  if (server == 0) {
    std::vector<char*> argv;
    for (auto& arg : args) argv.push_back(arg.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  std::string port;
  for (int k = 0; k < 200 && port.empty(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    std::ifstream(port_file) >> port;
  }
  const std::string address = "127.0.0.1:" + port;
  auto channel = rsp::clients::MakeChannel(address, credentials);
  auto stub = pb::SlamService::NewStub(channel);
  auto options = rsp::core::DefaultPipelineOptions(LoadScenario());
  // The load world has ten posts. A session reserves the server's memory for its landmark cap
  // (an EKF at the default 1,000: 176 MiB), which held a 24 GiB machine to 102 sessions.
  options.maintenance.max_landmarks = 100;
  const double rss_before = ResidentMegabytes(server);
  for (int s = 0; s < sessions; ++s) {
    pb::CreateSessionRequest request;
    request.set_session_id("load-" + std::to_string(s));
    rsp::proto::ToProto(options, request.mutable_config());
    request.mutable_initial_pose()->set_x(0.5);
    request.mutable_initial_pose()->set_y(0.5);
    grpc::ClientContext context;
    pb::Session response;
    const grpc::Status created = stub->CreateSession(&context, request, &response);
    if (!created.ok()) {
      // A row over fewer sessions than asked would be quoted as the asked-for load: stop.
      std::fprintf(stderr, "load_bench: CreateSession %d of %d failed (%d): %s\n", s + 1, sessions,
                   created.error_code(), created.error_message().c_str());
      kill(server, SIGTERM);
      waitpid(server, nullptr, 0);
      std::exit(1);
    }
  }

  if (idle_seconds > 0.0) {
    // The sessions as created, before any input or watcher: what each costs while idle.
    const double rss_after = ResidentMegabytes(server);
    const double cpu_start = ProcessCpuSeconds(server);
    std::this_thread::sleep_for(std::chrono::duration<double>(idle_seconds));
    const double idle_cpu = ProcessCpuSeconds(server) - cpu_start;
    std::printf(
        "# idle: %d sessions, %.3f MB resident each (%.1f -> %.1f MB), server CPU %.2f %% "
        "over %g s\n",
        sessions, (rss_after - rss_before) / sessions, rss_before, rss_after,
        100.0 * idle_cpu / idle_seconds, idle_seconds);
  }

  // Send times per session and message; watchers turn them into latencies.
  std::vector<std::vector<Clock::time_point>> sent(
      sessions, std::vector<Clock::time_point>(stream.messages.size()));
  // Robot time of an update -> the message that caused it: a scan when the server extrapolates
  // to the scan's time, else the odometry (which then also carries the scan before it).
  std::map<double, size_t> message_at;
  for (size_t k = 0; k < stream.messages.size(); ++k) message_at[stream.messages[k].time()] = k;
  std::vector<size_t> progress(sessions, 0);
  double max_lag_s = 0.0;

  // The load generator is one thread driving every stream and watcher through a completion
  // queue, so that it costs far less than the server it measures.
  grpc::CompletionQueue cq;
  struct Robot {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientAsyncReaderWriter<pb::SensorMessage, pb::StreamAck>> stream;
    pb::StreamAck ack;
    size_t next = 0;       // Next message to send.
    bool writing = false;  // One write in flight at a time.
    bool done = false;     // WritesDone sent.
    uint64_t sequence = 0;
    grpc::Status status;
  };
  struct Watch {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientAsyncReader<pb::Update>> reader;
    pb::Update update;
    int session = 0;
    rsp::clients::WatchedMap map;
    size_t scan_seen = SIZE_MAX;
    bool ended = false;
    grpc::Status status;
  };
  enum Kind : int {
    kStart,
    kWrite,
    kRead,
    kWritesDone,
    kFinish,
    kWatchStart,
    kWatchRead,
    kWatchFinish
  };
  struct Tag {
    Kind kind;
    int index;
  };
  std::vector<Robot> robots(sessions);
  std::vector<Watch> watches(static_cast<size_t>(sessions) * watchers);
  std::vector<std::unique_ptr<Tag>> tags;
  auto tag = [&](Kind kind, int index) {
    tags.push_back(std::make_unique<Tag>(Tag{kind, index}));
    return static_cast<void*>(tags.back().get());
  };
  for (size_t w = 0; w < watches.size(); ++w) {
    Watch& watch = watches[w];
    watch.session = static_cast<int>(w) / watchers;
    pb::WatchRequest request;
    request.set_session_id("load-" + std::to_string(watch.session));
    request.set_max_pose_rate_hz(pose_rate);
    request.set_max_update_rate_hz(watch_rate);
    watch.reader = stub->PrepareAsyncWatch(&watch.context, request, &cq);
    watch.reader->StartCall(tag(kWatchStart, static_cast<int>(w)));
  }
  for (int s = 0; s < sessions; ++s) {
    robots[s].stream = stub->PrepareAsyncStreamSensors(&robots[s].context, &cq);
    robots[s].stream->StartCall(tag(kStart, s));
  }

  std::vector<double> input_latency, scan_latency;
  uint64_t updates = 0, conflated = 0;
  const auto start = Clock::now() + std::chrono::milliseconds(500);
  // Sessions start at phases spread over phase_ms.
  auto due = [&](int s, size_t k) {
    return start +
           std::chrono::microseconds(
               static_cast<int64_t>(1000.0 * phase_ms * s / std::max(1, sessions))) +
           std::chrono::duration_cast<Clock::duration>(
               std::chrono::duration<double>(stream.messages[k].time()));
  };
  Clock::time_point stop = start;
  size_t last_message = 0;
  while (last_message < stream.messages.size() && stream.messages[last_message].time() <= seconds) {
    ++last_message;
  }
  auto try_write = [&](int s) {
    Robot& robot = robots[s];
    if (robot.writing || robot.done || robot.sequence == 0) return;
    if (robot.next >= last_message) {
      robot.done = true;
      stop = std::max(stop, Clock::now());
      robot.stream->WritesDone(tag(kWritesDone, s));
      return;
    }
    // The inputs of one message: one, or a batch as SensorStreamer gathers it (the odometry
    // since the last scan and the scan, at most batch_ms), sent once its last input is due.
    size_t end = robot.next + 1;
    while (batch_ms > 0 && end < last_message && !stream.is_scan[end - 1] &&
           stream.messages[end].time() - stream.messages[robot.next].time() < 1e-3 * batch_ms) {
      ++end;
    }
    if (due(s, end - 1) > Clock::now()) return;
    pb::SensorMessage message;
    if (end - robot.next == 1) {
      message = stream.messages[robot.next];
    } else {
      for (size_t k = robot.next; k < end; ++k) {
        *message.mutable_batch()->add_inputs() = stream.messages[k];
      }
    }
    message.set_sequence(robot.next + 1);
    // Latency counts from when the robot had the input: a batch's wait is in it.
    for (size_t k = robot.next; k < end; ++k) sent[s][k] = due(s, k);
    progress[s] = end;
    robot.next = end;
    robot.writing = true;
    robot.stream->Write(message, tag(kWrite, s));
  };
  int finished_robots = 0, finished_watches = 0;
  double cpu_before = 0.0, client_cpu_before = 0.0;
  bool measuring = false;
  // Until every robot has finished; the watchers are ended after the lag measurement below.
  while (finished_robots < sessions) {
    if (!measuring && Clock::now() >= start) {
      measuring = true;
      cpu_before = ProcessCpuSeconds(server);
      client_cpu_before = SelfCpuSeconds();
    }
    // Wake at the next due message (1 ms granularity is far below the 10 ms odometry period).
    void* raw = nullptr;
    bool ok = false;
    const auto status =
        cq.AsyncNext(&raw, &ok, std::chrono::system_clock::now() + std::chrono::microseconds(500));
    if (status == grpc::CompletionQueue::SHUTDOWN) break;
    if (status == grpc::CompletionQueue::GOT_EVENT) {
      const Tag& t = *static_cast<Tag*>(raw);
      if (t.kind <= kFinish) {
        Robot& robot = robots[t.index];
        switch (t.kind) {
          case kStart: {
            pb::SensorMessage open;
            open.mutable_open()->set_session_id("load-" + std::to_string(t.index));
            open.mutable_open()->set_stream_id("robot");
            robot.writing = true;
            robot.stream->Write(open, tag(kWrite, t.index));
            robot.sequence = 1;
            robot.stream->Read(&robot.ack, tag(kRead, t.index));
            break;
          }
          case kWrite:
            robot.writing = false;
            break;
          case kRead:
            if (ok) robot.stream->Read(&robot.ack, tag(kRead, t.index));
            break;
          case kWritesDone:
            robot.stream->Finish(&robot.status, tag(kFinish, t.index));
            break;
          case kFinish:
            ++finished_robots;
            break;
          default:
            break;
        }
      } else {
        Watch& watch = watches[t.index];
        const int s = watch.session;
        switch (t.kind) {
          case kWatchStart:
            watch.reader->Read(&watch.update, tag(kWatchRead, t.index));
            break;
          case kWatchRead: {
            if (!ok) {
              watch.reader->Finish(&watch.status, tag(kWatchFinish, t.index));
              break;
            }
            const auto now = Clock::now();
            watch.map.Apply(watch.update);
            ++updates;
            conflated = std::max<uint64_t>(conflated, watch.map.conflated_updates);
            const auto it = message_at.find(watch.map.robot_time);
            if (!watch.update.snapshot() && it != message_at.end() && progress[s] > it->second) {
              const size_t k = it->second;
              auto since = [&](size_t m) {
                return std::chrono::duration<double, std::milli>(now - sent[s][m]).count();
              };
              input_latency.push_back(since(k));
              if (stream.is_scan[k]) {
                scan_latency.push_back(since(k));
                watch.scan_seen = k;
              } else if (k > 0 && stream.is_scan[k - 1] && watch.scan_seen != k - 1) {
                scan_latency.push_back(since(k - 1));  // Interpolating: applied with this odometry.
              }
            }
            watch.reader->Read(&watch.update, tag(kWatchRead, t.index));
            break;
          }
          case kWatchFinish:
            ++finished_watches;
            break;
          default:
            break;
        }
      }
    }
    for (int s = 0; s < sessions; ++s) try_write(s);
  }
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
      if (pose.applied_messages() >= progress[s]) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    max_lag_s = std::max(max_lag_s, std::chrono::duration<double>(Clock::now() - stop).count());
  }
  kill(server, SIGTERM);  // Graceful stop: watchers get their final update and end.
  while (finished_watches < static_cast<int>(watches.size())) {
    void* raw = nullptr;
    bool ok = false;
    if (cq.Next(&raw, &ok) == false) break;
    const Tag& t = *static_cast<Tag*>(raw);
    if (t.kind == kWatchRead) {
      if (ok) {
        watches[t.index].reader->Read(&watches[t.index].update, tag(kWatchRead, t.index));
      } else {
        watches[t.index].reader->Finish(&watches[t.index].status, tag(kWatchFinish, t.index));
      }
    } else if (t.kind == kWatchFinish) {
      ++finished_watches;
    } else if (t.kind == kRead && ok) {
      robots[t.index].stream->Read(&robots[t.index].ack, tag(kRead, t.index));
    }
  }
  waitpid(server, nullptr, 0);
  cq.Shutdown();
  void* drained;
  bool drained_ok;
  while (cq.Next(&drained, &drained_ok)) {
  }

  Row row{};
  row.transport = transport;
  row.durability = durability;
  row.batch_ms = batch_ms;
  uint64_t stored_bytes = 0;
  std::error_code error;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(data_dir, error)) {
    if (entry.is_regular_file()) stored_bytes += entry.file_size();
  }
  std::filesystem::remove_all(data_dir, error);
  row.mb_per_robot_hour = stored_bytes / 1e6 / sessions / (wall / 3600.0);
  row.sessions = sessions;
  row.watchers = watchers;
  row.watch_rate = watch_rate;
  size_t messages = 0;
  for (int s = 0; s < sessions; ++s) messages += progress[s];
  row.input_rate = messages / wall;
  row.update_rate = updates / wall;
  row.input_p50 = Percentile(input_latency, 0.5);
  row.input_p99 = Percentile(input_latency, 0.99);
  row.scan_p50 = Percentile(scan_latency, 0.5);
  row.scan_p99 = Percentile(scan_latency, 0.99);
  row.scan_p999 = Percentile(scan_latency, 0.999);
  row.cpu_percent = 100.0 * cpu / wall;
  row.cpu_percent_per_robot = row.cpu_percent / sessions;  // The figure: % of a core.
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
  double phase_ms = 100.0;
  std::string server_path = RSP_SERVER_PATH;
  std::string sessions_list = "1,10,50,100";
  std::string durability_list = "none";
  std::string transport_list = "plaintext";
  std::string batch_list = "0,100";
  std::string watch_rate_list = "0";
  double idle_seconds = 0.0;
  CLI::App app("N real-time sessions against a separate rsp-server process.", "load_bench");
  app.add_option("--sessions", sessions_list, "comma-separated session counts")
      ->capture_default_str();
  app.add_option("--watchers", watchers, "watchers per session")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--seconds", seconds, "seconds per run")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--pose-rate", pose_rate, "watchers' max_pose_rate_hz (0: every step)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--phase-ms", phase_ms, "robots' phases spread over this many ms")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--durability", durability_list,
                 "comma-separated: none, or an --fsync policy with a --data-dir")
      ->capture_default_str();
  app.add_option("--transport", transport_list,
                 "comma-separated: plaintext, tls (TLS and bearer tokens)")
      ->capture_default_str();
  app.add_option("--batch-ms", batch_list,
                 "comma-separated: each robot's batch span in ms (0: every input alone, as an "
                 "old client; 100: the streamer's default), side by side")
      ->capture_default_str();
  app.add_option("--watch-rate", watch_rate_list,
                 "comma-separated: the watchers' max_update_rate_hz (updates per second of wall "
                 "time; 0: no limit), side by side")
      ->capture_default_str();
  app.add_option("--idle-seconds", idle_seconds,
                 "before each run, the created sessions idle this long: their resident memory "
                 "and the server's CPU meanwhile (0: not measured)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--server", server_path, "the rsp-server binary")->check(CLI::ExistingFile);
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  session_counts = ParseList(sessions_list);
  signal(SIGPIPE, SIG_IGN);
  const Stream stream = MakeStream(seconds + 1.0);
  std::printf(
      "load_bench: %.0f s per run, 100 Hz odometry + 10 Hz 361-beam scans per session, "
      "%d watcher(s) per session at max_pose_rate_hz %g, robots' phases over %g ms, "
      "server %s, %u cores\n",
      seconds, watchers, pose_rate, phase_ms, server_path.c_str(),
      std::thread::hardware_concurrency());
  std::printf(
      "latency: from the robot having an input (its time in the run; a batch's inputs wait for "
      "its last) to a watcher receiving the update it caused (with scan_timing INTERPOLATE a "
      "scan also waits for the next odometry, 5.8 ms here); msgs/s in counts inputs.\n\n");
  std::printf(
      "%9s %8s %6s %6s %10s %8s %8s %10s %10s %10s %10s %10s %10s %10s %8s %12s %10s %8s %10s "
      "%6s\n",
      "transport", "durable", "batch", "w rate", "MB/robot-h", "sessions", "watchers", "msgs/s in",
      "upd/s out", "in p50 ms", "in p99 ms", "scan p50", "scan p99", "scan p99.9", "srv cpu%",
      "srv %/robot", "client cpu%", "lag s", "conflated", "keeps");
  auto split = [](const std::string& text) {
    std::vector<std::string> items;
    std::stringstream list(text);
    std::string item;
    while (std::getline(list, item, ',')) items.push_back(item);
    return items;
  };
  const std::vector<std::string> durabilities = split(durability_list);
  const std::vector<std::string> transports = split(transport_list);
  for (const auto& transport : transports) {
    if (transport != "plaintext" && transport != "tls") {
      std::fprintf(stderr, "load_bench: --transport takes plaintext or tls, got '%s'\n",
                   transport.c_str());
      return 2;
    }
  }
  const std::vector<int> batches = ParseList(batch_list);
  std::vector<double> watch_rates;
  for (const auto& item : split(watch_rate_list)) watch_rates.push_back(std::stod(item));
  for (const int sessions : session_counts) {
    for (const auto& durability : durabilities) {
      for (const auto& transport : transports) {
        for (const int batch_ms : batches) {
          for (const double watch_rate : watch_rates) {
            const Row r = Run(server_path, transport, durability, batch_ms, sessions, watchers,
                              pose_rate, watch_rate, phase_ms, seconds, idle_seconds, stream);
            std::printf(
                "%9s %8s %6d %6g %10.1f %8d %8d %10.0f %10.0f %10.2f %10.2f %10.2f %10.2f %10.2f "
                "%8.1f %12.3f %10.1f %8.3f %10llu %6s\n",
                r.transport.c_str(), r.durability.c_str(), r.batch_ms, r.watch_rate,
                r.mb_per_robot_hour, r.sessions, r.watchers, r.input_rate, r.update_rate,
                r.input_p50, r.input_p99, r.scan_p50, r.scan_p99, r.scan_p999, r.cpu_percent,
                r.cpu_percent_per_robot, r.client_cpu_percent, r.max_lag_s,
                static_cast<unsigned long long>(r.conflated), r.keeps_up ? "yes" : "NO");
            std::fflush(stdout);
          }
        }
      }
    }
  }
  if (std::find(transports.begin(), transports.end(), "tls") != transports.end()) {
    std::filesystem::remove_all(CertificateDir());
  }
  return 0;
}
