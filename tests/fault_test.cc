// Fault injection with the real programs as separate processes: rsp-server, rsp-player-sim and
// rsp-player-bridge, killed, silenced and cut while they work. Each fault must end in a clear
// outcome within a bound (an exit with a message, or recovery), never a hang, and the session
// must keep everything that was acknowledged.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "clients/lib/link_emulator.h"
#include "clients/lib/rsp_client.h"
#include "tests/support/child_process.h"
#include "tests/support/test_deadlines.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using testing::ChildProcess;
using testing::ReadFile;
using testing::Scaled;
using namespace std::chrono_literals;

// The programs of one test, in a scratch folder, each on a port it chose.
class FaultTest : public ::testing::Test {
 protected:
  void SetUp() override { StartServer(); }

  void StartServer() {
    const std::string port_file = dir_ + "/server.port";
    std::filesystem::remove(port_file);
    server_ = ChildProcess({RSP_SERVER_BINARY, "--listen", "127.0.0.1:0", "--port-file", port_file},
                           SIGKILL, dir_ + "/server.log");
    const int port = testing::ReadPortFile(port_file, 10s);
    ASSERT_GT(port, 0) << ReadFile(dir_ + "/server.log");
    server_address_ = "127.0.0.1:" + std::to_string(port);
  }

  void StartRobot(const std::vector<std::string>& extra) {
    const std::string port_file = dir_ + "/player.port";
    std::vector<std::string> argv = {RSP_PLAYER_SIM_BINARY, "--listen", "127.0.0.1:0",
                                     "--port-file",         port_file,  "--scenario",
                                     "case-study-one"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    robot_ = ChildProcess(argv, SIGKILL, dir_ + "/player.log");
    const int port = testing::ReadPortFile(port_file, 10s);
    ASSERT_GT(port, 0) << ReadFile(dir_ + "/player.log");
    robot_address_ = "127.0.0.1:" + std::to_string(port);
  }

  ChildProcess StartBridge(const std::string& session, const std::vector<std::string>& extra,
                           const std::string& log_name = "bridge.log") {
    std::vector<std::string> argv = {
        RSP_BRIDGE_BINARY,
        "--server",
        server_address_,
        "--session",
        session,
        "--player",
        robot_address_,
        "--config",
        std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto",
        "--initial-pose",
        "0.5,0.5,0",
        "--player-timeout-ms",
        "500"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return ChildProcess(argv, SIGKILL, dir_ + "/" + log_name);
  }

  uint64_t Applied(const std::string& session) {
    clients::SlamClient client(clients::MakeChannel(server_address_));
    pb::Session found;
    const grpc::Status status = client.GetSession(session, &found);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return found.applied_messages();
  }

  // The bridge's final line: "... N odometry + M scans ...": N + M.
  static uint64_t Streamed(const std::string& log) {
    std::smatch match;
    if (!std::regex_search(log, match, std::regex("(\\d+) odometry \\+ (\\d+) scans over"))) {
      return 0;
    }
    return std::stoull(match[1]) + std::stoull(match[2]);
  }

  // Waits until the session has applied something (the run is under way).
  void WaitForData(const std::string& session) {
    for (int k = 0; k < 500; ++k) {
      clients::SlamClient client(clients::MakeChannel(server_address_));
      pb::Session found;
      if (client.GetSession(session, &found).ok() && found.applied_messages() > 50) return;
      std::this_thread::sleep_for(20ms);
    }
    FAIL() << "no data reached session " << session;
  }

  testing::ScratchDir scratch_{"rsp_fault_test"};
  const std::string dir_ = scratch_.path();
  ChildProcess server_, robot_;
  std::string server_address_, robot_address_;
};

TEST_F(FaultTest, PlayerKilledMidRunEndsTheBridgeCleanlyWithEverythingItSentApplied) {
  StartRobot({"--speed", "2"});
  ChildProcess bridge = StartBridge("player-killed", {});
  WaitForData("player-killed");
  robot_.Stop(SIGKILL);
  const auto status = bridge.WaitFor(15s);
  ASSERT_TRUE(status) << "the bridge did not end after its Player server was killed";
  const std::string log = ReadFile(dir_ + "/bridge.log");
  EXPECT_EQ(WEXITSTATUS(*status), 0) << log;
  EXPECT_NE(log.find("Player link ended"), std::string::npos) << log;
  EXPECT_GT(Streamed(log), 50u) << log;
  EXPECT_EQ(Applied("player-killed"), Streamed(log)) << log;
}

TEST_F(FaultTest, ASilentPlayerServerIsDetectedAndTheRunEnds) {
  StartRobot({"--speed", "4", "--go-silent-after", "3"});
  ChildProcess bridge = StartBridge("player-silent", {});
  const auto status = bridge.WaitFor(20s);
  ASSERT_TRUE(status) << "the bridge still waits on a Player server that went silent";
  const std::string log = ReadFile(dir_ + "/bridge.log");
  EXPECT_EQ(WEXITSTATUS(*status), 4) << log;  // Told apart from a normal end (exit 0).
  EXPECT_NE(log.find("silent for 500 ms"), std::string::npos) << log;
  EXPECT_NE(log.find("ended on a silent Player server"), std::string::npos) << log;
  EXPECT_EQ(Applied("player-silent"), Streamed(log)) << log;
}

// A bridge stopped (SIGSTOP: a debugger, a long stall) for three times its Player timeout: the
// time it was stopped is not Player's silence, and what waited in the socket is read on resume.
TEST_F(FaultTest, AStoppedBridgeResumesWithoutTakingItsStopForSilence) {
  StartRobot({"--speed", "4", "--laps", "1"});  // About 10 s; 1.5 s is ~660 queued messages.
  ChildProcess bridge = StartBridge("stopped", {});
  WaitForData("stopped");
  bridge.Signal(SIGSTOP);
  std::this_thread::sleep_for(1500ms);
  bridge.Signal(SIGCONT);
  const auto status = bridge.WaitFor(Scaled(60s));
  ASSERT_TRUE(status) << "the bridge did not finish";
  const std::string log = ReadFile(dir_ + "/bridge.log");
  EXPECT_EQ(WEXITSTATUS(*status), 0) << log;
  EXPECT_EQ(log.find("silent"), std::string::npos) << log;
  EXPECT_GT(Streamed(log), 3000u) << "the whole lap, not what came before the stop: " << log;
  EXPECT_EQ(Applied("stopped"), Streamed(log)) << log;
}

TEST_F(FaultTest, ACutServerLinkLosesNothing) {
  StartRobot({"--speed", "8", "--laps", "1"});  // About 5 s.
  // Bridge -> link emulator (cut every 1.5 s) -> rsp-server.
  std::unique_ptr<clients::LinkEmulator> link;
  const int server_port = std::stoi(server_address_.substr(server_address_.rfind(':') + 1));
  ASSERT_TRUE(clients::LinkEmulator::Start({0.0, 0.0, 0.0, 1.5, 7}, "127.0.0.1",
                                           static_cast<uint16_t>(server_port), &link)
                  .ok());
  const std::string direct = server_address_;
  server_address_ = "127.0.0.1:" + std::to_string(link->port());
  ChildProcess bridge = StartBridge("link-cut", {});
  const auto status = bridge.WaitFor(60s);
  server_address_ = direct;
  ASSERT_TRUE(status) << "the bridge did not finish";
  const std::string log = ReadFile(dir_ + "/bridge.log");
  EXPECT_EQ(WEXITSTATUS(*status), 0) << log;
  EXPECT_GE(link->cuts(), 2);
  EXPECT_GT(Streamed(log), 1000u) << log;
  EXPECT_EQ(Applied("link-cut"), Streamed(log)) << "lost or doubled across the cuts\n" << log;
}

TEST_F(FaultTest, SigtermStopsTheServerGracefullyAndTheBridgeGivesUpWithAReason) {
  StartRobot({"--speed", "2"});
  ChildProcess bridge = StartBridge("sigterm", {"--max-reconnects", "3"});
  WaitForData("sigterm");
  clients::MapWatcher watcher(clients::MakeChannel(server_address_), "sigterm");
  grpc::Status watch_status;
  std::thread watching([&] { watch_status = watcher.Run(); });
  std::this_thread::sleep_for(200ms);
  server_.Signal(SIGTERM);
  const auto server_status = server_.WaitFor(15s);
  ASSERT_TRUE(server_status) << "rsp-server did not stop on SIGTERM";
  EXPECT_TRUE(WIFEXITED(*server_status) && WEXITSTATUS(*server_status) == 0);
  watching.join();
  EXPECT_TRUE(watch_status.ok()) << watch_status.error_message();
  EXPECT_TRUE(watcher.map().final) << "a watcher gets the final update on a graceful stop";
  const auto status = bridge.WaitFor(30s);
  ASSERT_TRUE(status) << "the bridge kept retrying a stopped server";
  const std::string log = ReadFile(dir_ + "/bridge.log");
  EXPECT_NE(WEXITSTATUS(*status), 0) << log;
  EXPECT_NE(log.find("StreamSensors"), std::string::npos) << log;
}

TEST_F(FaultTest, SigkilledServerEndsWatchersAndTheBridgeWithErrorsNotHangs) {
  StartRobot({"--speed", "2"});
  ChildProcess bridge = StartBridge("sigkill", {"--max-reconnects", "3"});
  WaitForData("sigkill");
  clients::MapWatcher watcher(clients::MakeChannel(server_address_), "sigkill");
  grpc::Status watch_status;
  std::thread watching([&] { watch_status = watcher.Run(); });
  std::this_thread::sleep_for(200ms);
  server_.Stop(SIGKILL);  // What survives this is the durable-sessions issue's.
  watching.join();
  EXPECT_EQ(watch_status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_FALSE(watcher.map().final);
  const auto status = bridge.WaitFor(30s);
  ASSERT_TRUE(status) << "the bridge kept retrying a dead server";
  EXPECT_NE(WEXITSTATUS(*status), 0) << ReadFile(dir_ + "/bridge.log");
}

TEST_F(FaultTest, AClientKilledMidMessageHarmsNothingAndARestartedBridgeGoesOn) {
  StartRobot({"--speed", "2", "--one-robot"});
  ChildProcess first = StartBridge("restarted", {"--player-reconnect-s", "0"}, "first.log");
  WaitForData("restarted");
  first.Stop(SIGKILL);  // Mid-stream: some messages half written, some unacknowledged.
  // A raw connection that sends half of an HTTP/2 preface and vanishes.
  {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(
        static_cast<uint16_t>(std::stoi(server_address_.substr(server_address_.rfind(':') + 1))));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
    const char half[] = "PRI * HTTP/2.0\r\n";
    ASSERT_GT(write(fd, half, sizeof(half) - 1), 0);
    close(fd);
  }
  // What the first bridge got in is applied in full before the second starts.
  uint64_t before = Applied("restarted");
  for (int k = 0; k < 50; ++k) {
    std::this_thread::sleep_for(300ms);
    const uint64_t now = Applied("restarted");
    if (now == before) break;
    before = now;
  }
  ASSERT_GT(before, 0u);
  // The robot goes on; a new bridge attaches to the same session and stream.
  ChildProcess second = StartBridge("restarted", {"--attach"}, "second.log");
  std::this_thread::sleep_for(3s);
  robot_.Stop(SIGKILL);  // Ends the run.
  const auto status = second.WaitFor(15s);
  ASSERT_TRUE(status);
  const std::string log = ReadFile(dir_ + "/second.log");
  EXPECT_EQ(WEXITSTATUS(*status), 0) << log;
  EXPECT_GT(Streamed(log), 50u) << log;
  // Everything the second bridge sent was applied after what the first left, or rejected
  // with a reason (its clock is based anew: messages older than the session's newest are
  // refused as going backwards): none of it was skipped as a resent duplicate of the first's.
  std::smatch rejected;
  ASSERT_TRUE(std::regex_search(log, rejected, std::regex("(\\d+) rejected"))) << log;
  EXPECT_EQ(Applied("restarted") + std::stoull(rejected[1]), before + Streamed(log)) << log;
}

}  // namespace
}  // namespace rsp::testing
