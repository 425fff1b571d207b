// Durable sessions with the real rsp-server as a separate process: killed with SIGKILL at
// random moments while a robot streams through the resuming client, restarted on its data
// directory each time; the run must end bit for bit as an uninterrupted one, nothing
// acknowledged lost, for every algorithm.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "core/eval/experiment.h"
#include "core/sim/simulator.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/grpc/health/v1/health.grpc.pb.h"
#include "proto/map_file.h"
#include "tests/support/child_process.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using testing::ChildProcess;
using testing::ReadFile;
using namespace std::chrono_literals;

// Case Study One as the robot sends it: each scan, then the odometry sample that covers it.
std::vector<pb::SensorMessage> CaseStudyOneMessages() {
  core::Simulator simulator(core::CaseStudyOne(), {}, 3);
  core::SimulationStep step;
  std::vector<pb::SensorMessage> messages;
  while (simulator.Next(&step)) {
    if (step.scan) messages.push_back(proto::ToProto(0, *step.scan));
    messages.push_back(proto::ToProto(0, step.odometry));
  }
  return messages;
}

// What the run ends with, as bytes: equal bytes are equal doubles.
struct Outcome {
  std::string map;
  std::string trajectory;
  uint64_t applied = 0;
};

// One rsp-server process on a fixed loopback port, restartable on the same data directory.
class Server {
 public:
  // `prefix` runs the server through another program (nsenter into a mount namespace).
  Server(std::string dir, std::vector<std::string> extra, std::vector<std::string> prefix = {})
      : dir_(std::move(dir)), extra_(std::move(extra)), prefix_(std::move(prefix)) {}

  void Start() {
    const std::string port_file = dir_ + "/server.port";
    std::filesystem::remove(port_file);
    // The first start picks a port; restarts take the same one, where the robot reconnects.
    std::vector<std::string> argv = prefix_;
    argv.insert(argv.end(), {RSP_SERVER_BINARY, "--listen", "127.0.0.1:" + std::to_string(port_),
                             "--port-file", port_file, "--log-level", "info"});
    argv.insert(argv.end(), extra_.begin(), extra_.end());
    ++starts_;
    process_ = ChildProcess(argv, SIGKILL, dir_ + "/server." + std::to_string(starts_) + ".log");
    port_ = testing::ReadPortFile(port_file, 30s);
    ASSERT_GT(port_, 0) << ReadFile(dir_ + "/server." + std::to_string(starts_) + ".log");
  }
  void Kill() { process_.Stop(SIGKILL); }

  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string log() const { return ReadFile(dir_ + "/server." + std::to_string(starts_) + ".log"); }

 private:
  const std::string dir_;
  const std::vector<std::string> extra_;
  const std::vector<std::string> prefix_;
  int port_ = 0;
  int starts_ = 0;
  ChildProcess process_;
};

pb::SessionConfig Config(core::Algorithm algorithm) {
  core::PipelineOptions options = core::DefaultPipelineOptions(core::CaseStudyOne());
  options.algorithm = algorithm;
  options.particles.pose_particles = 50;  // Keeps the particle runs short.
  pb::SessionConfig config;
  proto::ToProto(options, &config);
  return config;
}

void Create(const std::string& address, core::Algorithm algorithm) {
  clients::SlamClient client(clients::MakeChannel(address));
  pb::Session session;
  const grpc::Status status =
      client.CreateSession("robot", Config(algorithm), core::CaseStudyOne().initial_pose, &session);
  ASSERT_TRUE(status.ok()) << status.error_message();
}

Outcome Read(const std::string& address) {
  clients::SlamClient client(clients::MakeChannel(address, 64 << 20));
  Outcome outcome;
  pb::MapResponse map;
  EXPECT_TRUE(client.GetMap("robot", &map).ok());
  outcome.map = map.SerializeAsString();
  outcome.applied = map.applied_messages();
  uint64_t from = 0;
  for (;;) {
    pb::TrajectoryResponse page;
    EXPECT_TRUE(client.GetTrajectoryPage("robot", from, 10000, &page).ok());
    for (const auto& pose : page.poses()) outcome.trajectory += pose.SerializeAsString();
    from = page.first_index() + static_cast<uint64_t>(page.poses_size());
    if (page.poses_size() == 0 || from >= page.total()) break;
  }
  return outcome;
}

// Streams every message, paced to last about `seconds`, through the resuming client.
void Stream(const std::string& address, const std::vector<pb::SensorMessage>& messages,
            double seconds, grpc::Status* status, int max_reconnects = 100000) {
  clients::StreamerOptions options;
  options.session_id = "robot";
  options.max_reconnects = max_reconnects;
  options.initial_backoff = 5ms;
  options.max_backoff = 50ms;
  clients::SensorStreamer streamer(clients::MakeChannel(address), options);
  const auto start = std::chrono::steady_clock::now();
  for (size_t k = 0; k < messages.size(); ++k) {
    std::this_thread::sleep_until(start +
                                  std::chrono::duration<double>(seconds * k / messages.size()));
    *status = streamer.Send(messages[k]);
    if (!status->ok()) return;
  }
  *status = streamer.Finish();
}

// The algorithm, the kills, the --fsync policy (each policy under kills once).
class DurabilityTest
    : public ::testing::TestWithParam<std::tuple<core::Algorithm, int, std::string>> {
 protected:
  testing::ScratchDir scratch_{"rsp_durability_test"};
  const std::string dir_ = scratch_.path();
};

TEST_P(DurabilityTest, SigkilledServerRestartsOnItsDataAndEndsBitForBitAsAnUninterruptedRun) {
  const auto [algorithm, kills, fsync] = GetParam();
  const std::vector<pb::SensorMessage> messages = CaseStudyOneMessages();

  Outcome reference;
  {
    Server server(dir_ + "/reference", {});
    std::filesystem::create_directories(dir_ + "/reference");
    server.Start();
    Create(server.address(), algorithm);
    grpc::Status status;
    Stream(server.address(), messages, 0.0, &status);
    ASSERT_TRUE(status.ok()) << status.error_message();
    reference = Read(server.address());
  }
  ASSERT_EQ(reference.applied, messages.size());

  // About 0.15 s of streaming between snapshots, each write paused half way for 60 ms (the
  // server's fault injection): a fair share of the kills land in the middle of one.
  const uint64_t snapshot_every = messages.size() / (3 * kills);
  ::setenv("RSP_FAULT_SNAPSHOT_PAUSE_MS", "60", 1);
  Server server(dir_, {"--data-dir", dir_ + "/data", "--fsync", fsync, "--snapshot-every",
                       std::to_string(snapshot_every)});
  server.Start();
  Create(server.address(), algorithm);
  grpc::Status streamed;
  std::atomic<bool> done{false};
  // About 0.3 s between kills, and the restarts between them.
  std::thread robot([&] {
    Stream(server.address(), messages, 0.45 * kills, &streamed);
    done = true;
  });
  const unsigned seed = std::random_device{}();
  std::mt19937 random(seed);
  SCOPED_TRACE("kill times seeded with " + std::to_string(seed));
  std::uniform_int_distribution<int> pause_ms(20, 400);
  // A snapshot-N.pb.tmp is a snapshot being written (its rename ends the write).
  const auto writing_snapshot = [&] {
    for (const auto& entry : std::filesystem::recursive_directory_iterator(dir_ + "/data")) {
      if (entry.path().extension() == ".tmp") return true;
    }
    return false;
  };
  int killed = 0, torn_snapshots = 0, aimed = 0;
  for (; killed < kills && !done; ++killed) {
    std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms(random)));
    if (killed % 5 == 4) {
      // Every fifth kill waits for a snapshot write to be under way (paused half way).
      ++aimed;
      for (int wait = 0; wait < 2000 && !writing_snapshot(); ++wait) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
    server.Kill();
    torn_snapshots += writing_snapshot();  // Killed in the middle of a snapshot write.
    if (killed + 1 == kills) ::unsetenv("RSP_FAULT_SNAPSHOT_PAUSE_MS");  // The rest runs as is.
    server.Start();
    if (HasFatalFailure()) break;
  }
  ::unsetenv("RSP_FAULT_SNAPSHOT_PAUSE_MS");
  robot.join();
  ASSERT_TRUE(streamed.ok()) << streamed.error_message() << "\n" << server.log();
  EXPECT_EQ(killed, kills) << "the robot finished before every kill: slow the stream";
  std::printf("%d kills, %d of them during a snapshot write (%d aimed at one)\n", killed,
              torn_snapshots, aimed);
  // An aimed kill misses when no snapshot starts within its wait or the write ends first (seen:
  // 6 of 10 hit); the particle filters' 2 aimed kills are not asked.
  if (aimed >= 10) {
    EXPECT_GE(torn_snapshots, aimed / 4) << "too few kills hit a snapshot write";
  }

  const Outcome durable = Read(server.address());
  EXPECT_EQ(durable.applied, messages.size()) << "acknowledged messages were lost";
  EXPECT_TRUE(durable.map == reference.map) << "the map differs from the uninterrupted run's";
  EXPECT_TRUE(durable.trajectory == reference.trajectory)
      << "the trajectory differs (" << durable.trajectory.size() << " bytes, uninterrupted "
      << reference.trajectory.size() << ")";

  // Finished and killed once more: the whole session comes back as it was, from a snapshot
  // and a few snapshot intervals of inputs after it (the newest may still have been queued).
  server.Kill();
  server.Start();
  const Outcome again = Read(server.address());
  EXPECT_TRUE(again.map == reference.map);
  EXPECT_EQ(again.applied, messages.size());
  std::smatch restored;
  const std::string log = server.log();
  ASSERT_TRUE(
      std::regex_search(log, restored, std::regex("1 sessions restored from (\\d+) journal")))
      << log;
  std::string files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir_ + "/data")) {
    if (entry.is_regular_file()) {
      files += entry.path().filename().string() + " " + std::to_string(entry.file_size()) + "\n";
    }
  }
  EXPECT_LE(static_cast<uint64_t>(std::stoi(restored[1])), 3 * snapshot_every) << log << files;
}

// A data directory the release before snapshot layout 6 wrote (commit 3d773ab, layout 5): one
// session per algorithm, named after it, from that release's `rsp-server --data-dir D
// --snapshot-every 3000` fed by `rsp-eval --scenario case-study-one --laps 1 --algorithm A
// --particles 50 --server S --session-id A --keep-session` of the same release, exported by its
// `rsp-map export` into expected/A.map, then stopped (SIGTERM). The EKF and the smoother keep only
// their final snapshot (a layout-5 snapshot read whole); the MPF and FastSLAM 2.0 only their
// snapshot at about 3,100 inputs and the journal after it (read, then about 1,500 inputs replayed
// by today's filters). Each session must end where that server left it, to the bit.
TEST(CompatibilityTest, ADataDirectoryOfTheLastLayoutComesBackAsItWas) {
  const std::filesystem::path fixture =
      std::filesystem::path(RSP_SOURCE_DIR) / "tests/testdata/data_dir_layout5";
  testing::ScratchDir scratch("rsp_compatibility_test");
  const std::string dir = scratch.path();
  // The server takes a lock and writes new snapshots: it gets a copy, never the repository's.
  std::filesystem::copy(fixture / "data", dir + "/data", std::filesystem::copy_options::recursive);
  Server server(dir, {"--data-dir", dir + "/data"});
  server.Start();
  clients::SlamClient client(clients::MakeChannel(server.address(), 64 << 20));
  pb::ListSessionsResponse sessions;
  ASSERT_TRUE(client.ListSessions(&sessions).ok());
  ASSERT_EQ(sessions.sessions_size(), 4) << server.log();
  for (const auto& entry : std::filesystem::directory_iterator(fixture / "expected")) {
    pb::SavedMap expected, restored;
    ASSERT_TRUE(proto::ReadMapFile(entry.path().string(), &expected).ok()) << entry.path();
    SCOPED_TRACE(expected.source_session_id() + " (" + entry.path().filename().string() + ")");
    std::string file;
    ASSERT_TRUE(client.ExportMap(expected.source_session_id(), &file).ok());
    ASSERT_TRUE(proto::DecodeMapFile(file, &restored).ok());
    EXPECT_EQ(restored.applied_messages(), expected.applied_messages());
    EXPECT_GT(restored.applied_messages(), 1000u);
    EXPECT_EQ(restored.robot_time(), expected.robot_time());
    EXPECT_EQ(restored.pose().SerializeAsString(), expected.pose().SerializeAsString());
    ASSERT_EQ(restored.landmarks_size(), expected.landmarks_size());
    EXPECT_GT(restored.landmarks_size(), 0);
    for (int k = 0; k < restored.landmarks_size(); ++k) {
      EXPECT_EQ(restored.landmarks(k).SerializeAsString(),
                expected.landmarks(k).SerializeAsString())
          << "landmark " << k;
    }
  }
  EXPECT_NE(server.log().find("4 sessions restored"), std::string::npos) << server.log();
}

// A data directory on a small file system that fills up while the robot streams (--fsync
// batch, snapshots on), then gets its space back. Before, 9195 of 11180 acknowledged messages
// were gone after a restart, with no rejection, no log line and health SERVING. The tmpfs
// lives in a mount namespace of its own (a holder process), so nothing outlives the test.
TEST(DiskFullTest, NothingUnwrittenIsAcknowledgedAndWritesResumeWhenSpaceReturns) {
  ASSERT_EQ(::geteuid(), 0u) << "mounting a tmpfs needs root (CI runs as root)";
  testing::ScratchDir scratch("rsp_disk_full_test");
  const std::string dir = scratch.path(), disk = dir + "/disk";
  std::filesystem::create_directories(disk);
  const std::vector<pb::SensorMessage> messages = CaseStudyOneMessages();
  Outcome reference;
  {
    Server server(dir + "/reference", {});
    std::filesystem::create_directories(dir + "/reference");
    server.Start();
    Create(server.address(), core::Algorithm::kEkf);
    grpc::Status status;
    Stream(server.address(), messages, 0.0, &status);
    ASSERT_TRUE(status.ok()) << status.error_message();
    reference = Read(server.address());
  }
  // The namespace's holder, and commands run in it.
  ChildProcess holder({"/usr/bin/unshare", "--mount", "--propagation", "private", "/bin/sh", "-c",
                       "mount -t tmpfs -o size=64m tmpfs '" + disk + "' && touch '" + disk +
                           "/mounted' && exec sleep 600"});
  const std::vector<std::string> in_namespace = {"/usr/bin/nsenter", "-t",
                                                 std::to_string(holder.pid()), "-m", "--"};
  auto run = [&](const std::string& command) {
    std::string line;
    for (const auto& word : in_namespace) line += word + " ";
    return std::system((line + "/bin/sh -c \"" + command + "\"").c_str());
  };
  for (int k = 0; k < 500 && run("test -e '" + disk + "/mounted'") != 0; ++k) {
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(run("test -e '" + disk + "/mounted'"), 0) << "the tmpfs did not come up";
  // All but about 200 KiB taken: the journal and its snapshots fill the rest early in the run.
  ASSERT_EQ(run("dd if=/dev/zero of='" + disk + "/filler' bs=1k count=65336 2>/dev/null"), 0);

  Server server(dir, {"--data-dir", disk + "/data", "--fsync", "batch", "--snapshot-every", "800"},
                in_namespace);
  server.Start();
  Create(server.address(), core::Algorithm::kEkf);
  grpc::Status streamed;
  // At most 2000 reconnects of at most 50 ms: the test ends, whatever the server does.
  std::thread robot([&] { Stream(server.address(), messages, 4.0, &streamed, 2000); });
  // The disk fills: the session says why it takes no input, then the space comes back.
  clients::SlamClient client(clients::MakeChannel(server.address()));
  std::string failure;
  for (int k = 0; k < 3000 && failure.empty(); ++k) {
    pb::StatsResponse stats;
    if (client.GetStats("robot", &stats).ok()) failure = stats.storage_failure();
    std::this_thread::sleep_for(2ms);
  }
  EXPECT_NE(failure.find("disk full"), std::string::npos) << failure;
  // The data directory's state is the server's: its health says so while the disk is full.
  const auto health = [&] {
    auto stub = grpc::health::v1::Health::NewStub(clients::MakeChannel(server.address()));
    grpc::ClientContext context;
    grpc::health::v1::HealthCheckResponse response;
    stub->Check(&context, {}, &response);
    return response.status();
  };
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  std::this_thread::sleep_for(300ms);  // The robot keeps trying against the full disk.
  ASSERT_EQ(run("rm '" + disk + "/filler'"), 0);
  robot.join();
  ASSERT_TRUE(streamed.ok()) << streamed.error_message() << "\n" << server.log();
  pb::StatsResponse stats;
  ASSERT_TRUE(client.GetStats("robot", &stats).ok());
  EXPECT_EQ(stats.storage_failure(), "");
  EXPECT_EQ(health(), grpc::health::v1::HealthCheckResponse::SERVING);
  const std::string log = server.log();
  EXPECT_NE(log.find("takes no input until the journal can be written"), std::string::npos);
  EXPECT_NE(log.find("takes input again"), std::string::npos) << log;

  const Outcome live = Read(server.address());
  EXPECT_EQ(live.applied, messages.size());
  EXPECT_TRUE(live.map == reference.map) << "the map differs from the uninterrupted run's";
  // Every acknowledged message is on disk: a restart brings all of them back.
  server.Kill();
  server.Start();
  const Outcome restored = Read(server.address());
  EXPECT_EQ(restored.applied, messages.size()) << "acknowledged messages were lost";
  EXPECT_TRUE(restored.map == reference.map);
  EXPECT_TRUE(restored.trajectory == reference.trajectory);
  server.Kill();
}

INSTANTIATE_TEST_SUITE_P(
    EveryAlgorithm, DurabilityTest,
    ::testing::Values(std::make_tuple(core::Algorithm::kEkf, 50, std::string("batch")),
                      std::make_tuple(core::Algorithm::kMpf, 10, std::string("always")),
                      std::make_tuple(core::Algorithm::kFastSlam2, 10, std::string("never"))),
    [](const auto& info) { return core::AlgorithmName(std::get<0>(info.param)); });

}  // namespace
}  // namespace rsp::testing
