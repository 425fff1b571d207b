// Soak (not a test, not in CI): N real-time sessions against a separate rsp-server process for
// a bounded time, every client through a link that is cut now and then, watchers joining and
// leaving. Every 10 s: the server's RSS and open file descriptors. Passes when RSS grows under
// 5 % after the warm-up, the descriptors are stable, and every acknowledged message is applied.
//
//   soak [--minutes 10] [--sessions 100] [--warmup-minutes 2] [--cut-every-s 30]
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/link_emulator.h"
#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "proto/config_options.h"
#include "proto/conversion.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace pb = rsp::v1;

// Case Study One, lap after lap, with a 361-beam laser: `seconds` of robot time.
std::vector<pb::SensorMessage> MakeStream(double seconds) {
  auto scenario = rsp::core::CaseStudyOne();
  scenario.laser.beam_count = 361;
  scenario.laser.angular_resolution_rad = rsp::core::kPi / 360.0;
  scenario.laps = 1000;
  rsp::core::Simulator simulator(scenario, {}, 1);
  rsp::core::SimulationStep step;
  std::vector<pb::SensorMessage> messages;
  while (simulator.Next(&step) && step.time < seconds) {
    if (step.scan) messages.push_back(rsp::proto::ToProto(0, *step.scan));
    messages.push_back(rsp::proto::ToProto(0, step.odometry));
  }
  return messages;
}

long StatusField(pid_t pid, const std::string& field) {  // kB, from /proc/PID/status.
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string name;
  long value = 0;
  while (status >> name) {
    if (name == field + ":") {
      status >> value;
      return value;
    }
    status.ignore(1 << 10, '\n');
  }
  return 0;
}

long OpenFiles(pid_t pid) {
  long count = 0;
  for (const auto& entry :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd")) {
    (void)entry;
    ++count;
  }
  return count;
}

}  // namespace

int main(int argc, char** argv) {
  double minutes = 10.0, warmup_minutes = 2.0, cut_every_s = 30.0;
  int sessions = 100;
  std::string server_path = RSP_SERVER_PATH;
  CLI::App app("Soak: N real-time sessions, cut links and changing watchers, bounded in time.",
               "soak");
  app.add_option("--minutes", minutes, "how long")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--sessions", sessions, "sessions")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--warmup-minutes", warmup_minutes, "RSS growth counts from then")
      ->capture_default_str();
  app.add_option("--cut-every-s", cut_every_s, "the link cuts every client connection this often")
      ->capture_default_str();
  app.add_option("--server", server_path, "rsp-server binary")->capture_default_str();
  if (const int code = rsp::common::ParseCommandLine(&app, argc, argv); code >= 0) return code;

  const std::string port_file = "/tmp/rsp_soak." + std::to_string(getpid()) + ".port";
  std::remove(port_file.c_str());
  const pid_t server = fork();
  if (server == 0) {
    execl(server_path.c_str(), server_path.c_str(), "--listen", "127.0.0.1:0", "--port-file",
          port_file.c_str(), "--log-level", "warn", "--max-sessions", "1000",
          "--max-trajectory-poses", "5000", nullptr);
    _exit(127);
  }
  std::string port;
  for (int k = 0; k < 400 && port.empty(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    std::ifstream(port_file) >> port;
  }
  if (port.empty()) {
    std::fprintf(stderr, "soak: rsp-server did not start\n");
    return 1;
  }
  std::unique_ptr<rsp::clients::LinkEmulator> link;
  rsp::clients::LinkOptions link_options;
  link_options.cut_every_s = cut_every_s;
  if (!rsp::clients::LinkEmulator::Start(link_options, "127.0.0.1",
                                         static_cast<uint16_t>(std::stoi(port)), &link)
           .ok()) {
    std::fprintf(stderr, "soak: no link emulator\n");
    return 1;
  }
  const std::string direct = "127.0.0.1:" + port;
  const std::string through_link = "127.0.0.1:" + std::to_string(link->port());
  const double seconds = minutes * 60.0;
  const auto stream = MakeStream(seconds + 5.0);
  rsp::clients::SlamClient admin(rsp::clients::MakeChannel(direct));
  const auto options = rsp::core::DefaultPipelineOptions(rsp::core::CaseStudyOne());
  pb::SessionConfig config;
  rsp::proto::ToProto(options, &config);
  config.mutable_laser()->set_beam_count(361);
  config.mutable_laser()->set_angular_resolution_rad(rsp::core::kPi / 360.0);
  for (int s = 0; s < sessions; ++s) {
    pb::Session created;
    const grpc::Status status =
        admin.CreateSession("soak-" + std::to_string(s), config, {0.5, 0.5, 0.0}, &created);
    if (!status.ok()) {
      std::fprintf(stderr, "soak: CreateSession: %s\n", status.error_message().c_str());
      return 1;
    }
  }

  // One streaming thread per session, in real time, spread over one scan period.
  const auto start = Clock::now();
  const auto end =
      start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  std::vector<uint64_t> sent(sessions, 0);
  std::vector<std::string> failures(sessions);
  std::vector<std::thread> streams;
  for (int s = 0; s < sessions; ++s) {
    streams.emplace_back([&, s] {
      rsp::clients::StreamerOptions streamer_options;
      streamer_options.session_id = "soak-" + std::to_string(s);
      streamer_options.stream_id = "robot";
      streamer_options.max_reconnects = 100000;
      rsp::clients::SensorStreamer streamer(rsp::clients::MakeChannel(through_link),
                                            streamer_options);
      const auto phase = std::chrono::microseconds(100000 * s / sessions);
      for (const auto& message : stream) {
        const auto due = start + phase +
                         std::chrono::duration_cast<Clock::duration>(
                             std::chrono::duration<double>(message.time()));
        if (due > end) break;
        std::this_thread::sleep_until(due);
        if (const grpc::Status status = streamer.Send(message); !status.ok()) {
          failures[s] = "Send: " + status.error_message();
          return;
        }
        ++sent[s];
      }
      if (const grpc::Status status = streamer.Finish(); !status.ok()) {
        failures[s] = "Finish: " + status.error_message();
      } else if (streamer.acknowledged() != sent[s]) {
        failures[s] = "acknowledged " + std::to_string(streamer.acknowledged()) + " of " +
                      std::to_string(sent[s]);
      }
    });
  }

  // Watchers come and go: every 2 s one joins a random session, and each leaves after 10 s.
  std::atomic<bool> stop{false};
  std::atomic<int64_t> watcher_updates{0}, watchers_started{0};
  std::thread watching([&] {
    std::mt19937 random(7);
    struct Live {
      std::unique_ptr<rsp::clients::MapWatcher> watcher;
      std::thread thread;
      Clock::time_point leave;
    };
    std::vector<Live> live;
    while (!stop) {
      Live joined;
      joined.watcher = std::make_unique<rsp::clients::MapWatcher>(
          rsp::clients::MakeChannel(through_link),
          "soak-" + std::to_string(std::uniform_int_distribution<int>(0, sessions - 1)(random)),
          10.0);
      joined.leave = Clock::now() + std::chrono::seconds(10);
      joined.thread = std::thread([&, w = joined.watcher.get()] {
        w->Run([&](const pb::Update&, const rsp::clients::WatchedMap&) { ++watcher_updates; });
      });
      ++watchers_started;
      live.push_back(std::move(joined));
      for (auto it = live.begin(); it != live.end();) {
        if (Clock::now() < it->leave) {
          ++it;
          continue;
        }
        it->watcher->Cancel();
        it->thread.join();
        it = live.erase(it);
      }
      std::this_thread::sleep_for(std::chrono::seconds(2));
    }
    for (auto& l : live) {
      l.watcher->Cancel();
      l.thread.join();
    }
  });

  std::printf("%8s %10s %8s %10s %8s\n", "t_s", "rss_MiB", "fds", "updates", "cuts");
  long rss_at_warmup = 0, rss_max_after = 0, fds_at_warmup = 0, fds_min = 1 << 30, fds_max = 0;
  for (double t = 10.0; t <= seconds + 0.1; t += 10.0) {
    std::this_thread::sleep_until(
        start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(t)));
    const long rss = StatusField(server, "VmRSS");
    const long fds = OpenFiles(server);
    std::printf("%8.0f %10.1f %8ld %10lld %8d\n", t, rss / 1024.0, fds,
                static_cast<long long>(watcher_updates.load()), link->cuts());
    std::fflush(stdout);
    if (t >= warmup_minutes * 60.0) {
      if (rss_at_warmup == 0) {
        rss_at_warmup = rss;
        fds_at_warmup = fds;
      }
      rss_max_after = std::max(rss_max_after, rss);
      fds_min = std::min(fds_min, fds);
      fds_max = std::max(fds_max, fds);
    }
  }
  for (auto& thread : streams) thread.join();
  stop = true;
  watching.join();

  uint64_t lost = 0, total = 0;
  int failed = 0;
  for (int s = 0; s < sessions; ++s) {
    pb::Session found;
    const std::string id = "soak-" + std::to_string(s);
    uint64_t applied = 0;
    for (int k = 0; k < 100; ++k) {  // The last acks may lead the last applies by a moment.
      if (admin.GetSession(id, &found).ok()) applied = found.applied_messages();
      if (applied >= sent[s]) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    total += sent[s];
    if (applied < sent[s]) lost += sent[s] - applied;
    if (!failures[s].empty()) {
      ++failed;
      std::fprintf(stderr, "soak: %s: %s\n", id.c_str(), failures[s].c_str());
    }
  }
  kill(server, SIGTERM);
  waitpid(server, nullptr, 0);
  const double growth =
      rss_at_warmup > 0 ? 100.0 * (rss_max_after - rss_at_warmup) / rss_at_warmup : 0.0;
  const bool pass = growth < 5.0 && fds_max - fds_min <= 10 && lost == 0 && failed == 0;
  std::printf(
      "soak: %d sessions, %.1f min, %d link cuts, %lld watchers joined and left, %llu messages "
      "acknowledged, %llu lost, %d streams failed; server RSS %.1f MiB at warm-up (%.1f min), "
      "max %.1f MiB after (%+.2f %%); fds %ld at warm-up, %ld-%ld after: %s\n",
      sessions, minutes, link->cuts(), static_cast<long long>(watchers_started.load()),
      static_cast<unsigned long long>(total), static_cast<unsigned long long>(lost), failed,
      rss_at_warmup / 1024.0, warmup_minutes, rss_max_after / 1024.0, growth, fds_at_warmup,
      fds_min, fds_max, pass ? "PASS" : "FAIL");
  return pass ? 0 : 1;
}
