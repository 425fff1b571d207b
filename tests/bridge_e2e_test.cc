// The bridge end to end: Player-protocol simulated robot -> rsp-player-bridge -> rsp-server, on
// loopback with port 0 everywhere, checked against the simulator's ground truth.
#include <gtest/gtest.h>

#include "clients/lib/rsp_client.h"
#include "clients/player/bridge.h"
#include "clients/player/player_client.h"
#include "clients/player/player_sim_server.h"
#include "server/api/config_file.h"
#include "server/rsp_server.h"
#include "tests/support/link_emulator.h"

namespace rsp {
namespace {

namespace pb = ::rsp::v1;

struct Truth {
  core::Pose2 final_pose;
  uint64_t odometry = 0, scans = 0;
};

Truth SimulatedTruth(const core::sim::Scenario& scenario, uint64_t seed) {
  core::sim::Simulator simulator(scenario, {}, seed);
  core::sim::SimulationStep step;
  Truth truth;
  while (simulator.Next(&step)) {
    truth.final_pose = step.true_pose;
    ++truth.odometry;
    truth.scans += step.scan.has_value();
  }
  return truth;
}

class BridgeE2eTest : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.listen = "127.0.0.1:0";
    ASSERT_TRUE(server::RspServer::Start(options, &server_).ok());
    scenario_ = core::sim::CaseStudyOne();
    scenario_.laps = 2;
  }

  void StartRobot(double speed) {
    player::PlayerSimOptions options;
    options.speed = speed;
    ASSERT_TRUE(player::PlayerSimServer::Start(
                    options, [this] { return player::MakeSimulatorSource(scenario_, {}, 3); }, &robot_)
                    .ok());
  }

  player::BridgeOptions Options(const std::string& session, bool pull) {
    player::BridgeOptions options;
    options.player_port = robot_->port();
    options.pull = pull;
    options.server = "127.0.0.1:" + std::to_string(server_->port());
    options.session_id = session;
    options.player_timeout_ms = 2000;
    EXPECT_TRUE(api::LoadConfigFile(std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto",
                                    &options.config).ok());
    options.config.mutable_laser()->clear_robot_t_sensor();  // Taken from Player's geometry.
    options.initial_x = scenario_.initial_pose.x;
    options.initial_y = scenario_.initial_pose.y;
    return options;
  }

  std::unique_ptr<server::RspServer> server_;
  std::unique_ptr<player::PlayerSimServer> robot_;
  core::sim::Scenario scenario_;
};

TEST_P(BridgeE2eTest, StreamsTheWholeRunAndTheSessionMapsEveryPost) {
  const bool pull = GetParam();
  // PULL is paced like a real robot (Player drops DATA past 1024 queued messages per client);
  // PUSH goes as fast as the socket takes it.
  if (pull) scenario_.laps = 1;
  StartRobot(pull ? 10.0 : 0.0);
  player::BridgeReport report;
  const core::Status status = player::RunBridge(Options("bridged", pull), &report);
  ASSERT_TRUE(status.ok()) << status.message();
  const Truth truth = SimulatedTruth(scenario_, 3);
  EXPECT_EQ(report.odometry, truth.odometry);
  EXPECT_EQ(report.scans, truth.scans);
  EXPECT_EQ(report.rejected, 0u);
  EXPECT_EQ(report.player_dropped, 0u);
  EXPECT_EQ(report.player_version, "3.1.1-rsp-sim");

  clients::SlamClient client(clients::MakeChannel("127.0.0.1:" + std::to_string(server_->port())));
  pb::MapResponse map;
  ASSERT_TRUE(client.GetMap("bridged", &map).ok());
  EXPECT_EQ(map.applied_messages(), truth.odometry + truth.scans);
  int confirmed = 0;
  for (const auto& cylinder : scenario_.world.cylinders) {
    double nearest = 1e9;
    for (const auto& landmark : map.landmarks()) {
      if (landmark.status() != pb::LANDMARK_CONFIRMED) continue;
      nearest = std::min(nearest, std::hypot(landmark.x() - cylinder.center.x(),
                                             landmark.y() - cylinder.center.y()));
    }
    EXPECT_LT(nearest, 0.05) << "post at " << cylinder.center.transpose();
  }
  for (const auto& landmark : map.landmarks()) confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  EXPECT_EQ(confirmed, 10);
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.final_pose.x,
                       map.pose().pose().y() - truth.final_pose.y), 0.05);
  std::printf("%s: %llu odometry + %llu scans, %.1f KB per robot second\n", pull ? "PULL" : "PUSH",
              static_cast<unsigned long long>(report.odometry),
              static_cast<unsigned long long>(report.scans),
              report.bytes_sent / 1e3 / report.robot_seconds);
}

TEST_F(BridgeE2eTest, BandwidthModeSendsObservationsAFractionOfTheBytesAndMapsTheSame) {
  StartRobot(0.0);
  player::BridgeReport raw, extracted;
  ASSERT_TRUE(player::RunBridge(Options("raw", false), &raw).ok());
  player::BridgeOptions options = Options("extracted", false);
  options.extract_on_robot = true;
  const core::Status status = player::RunBridge(options, &extracted);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(extracted.scans, raw.scans);
  EXPECT_EQ(extracted.scans_rejected_locally, 0u);
  EXPECT_GT(extracted.observations, extracted.scans);  // Usually more than one post in view.
  const double raw_rate = raw.bytes_sent / raw.robot_seconds;
  const double extracted_rate = extracted.bytes_sent / extracted.robot_seconds;
  std::printf("raw scans %.1f KB/s, extracted observations %.1f KB/s (%.1fx less)\n",
              raw_rate / 1e3, extracted_rate / 1e3, raw_rate / extracted_rate);
  // Scans shrink ~20x; the 100 Hz odometry (~4 KB/s) then dominates: measured 4.7x overall.
  EXPECT_LT(extracted_rate, raw_rate / 4.0);

  // The server extracts with the same code and options: the maps agree closely.
  clients::SlamClient client(clients::MakeChannel("127.0.0.1:" + std::to_string(server_->port())));
  pb::MapResponse raw_map, extracted_map;
  ASSERT_TRUE(client.GetMap("raw", &raw_map).ok());
  ASSERT_TRUE(client.GetMap("extracted", &extracted_map).ok());
  ASSERT_EQ(extracted_map.landmarks_size(), raw_map.landmarks_size());
  for (int k = 0; k < raw_map.landmarks_size(); ++k) {
    EXPECT_NEAR(extracted_map.landmarks(k).x(), raw_map.landmarks(k).x(), 1e-3);
    EXPECT_NEAR(extracted_map.landmarks(k).y(), raw_map.landmarks(k).y(), 1e-3);
  }
}

TEST_F(BridgeE2eTest, OverASlowJitteryLinkThatKeepsDroppingTheMapEqualsTheCleanLinks) {
  StartRobot(0.0);
  player::BridgeReport clean, lossy;
  ASSERT_TRUE(player::RunBridge(Options("clean", false), &clean).ok());
  // 5 ms + up to 5 ms of latency, 1 MB/s, and every connection cut every 0.6 s.
  std::unique_ptr<testing::LinkEmulator> link;
  ASSERT_TRUE(testing::LinkEmulator::Start({0.005, 0.005, 1e6, 0.6, 7}, "127.0.0.1",
                                           server_->port(), &link).ok());
  player::BridgeOptions options = Options("lossy", false);
  options.server = "127.0.0.1:" + std::to_string(link->port());
  const core::Status status = player::RunBridge(options, &lossy);
  ASSERT_TRUE(status.ok()) << status.message();
  std::printf("%d cuts, %d reconnects, %.1f s over the link (%.1f s clean)\n", link->cuts(),
              lossy.reconnects, lossy.wall_seconds, clean.wall_seconds);
  EXPECT_GE(link->cuts(), 2);
  EXPECT_GE(lossy.reconnects, 1);
  clients::SlamClient client(clients::MakeChannel("127.0.0.1:" + std::to_string(server_->port())));
  pb::MapResponse clean_map, lossy_map;
  ASSERT_TRUE(client.GetMap("clean", &clean_map).ok());
  ASSERT_TRUE(client.GetMap("lossy", &lossy_map).ok());
  EXPECT_EQ(lossy_map.applied_messages(), clean_map.applied_messages());  // None lost or doubled.
  EXPECT_EQ(lossy_map.pose().SerializeAsString(), clean_map.pose().SerializeAsString());
  ASSERT_EQ(lossy_map.landmarks_size(), clean_map.landmarks_size());
  for (int k = 0; k < clean_map.landmarks_size(); ++k) {
    EXPECT_EQ(lossy_map.landmarks(k).SerializeAsString(), clean_map.landmarks(k).SerializeAsString());
  }
}

INSTANTIATE_TEST_SUITE_P(DataModes, BridgeE2eTest, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Pull" : "Push"; });

TEST(PlayerClientTest, ReportsAnAbsentServerAndAnUnknownDevice) {
  player::PlayerClient client;
  // A port nothing listens on: take one from a server that has stopped.
  uint16_t closed_port = 0;
  {
    std::unique_ptr<player::PlayerSimServer> gone;
    ASSERT_TRUE(player::PlayerSimServer::Start({}, [] { return nullptr; }, &gone).ok());
    closed_port = gone->port();
  }
  const core::Status absent = client.Connect("127.0.0.1", closed_port, std::chrono::milliseconds(500));
  EXPECT_EQ(absent.code(), core::StatusCode::kUnavailable);
  EXPECT_NE(absent.message().find(std::to_string(closed_port)), std::string::npos);

  std::unique_ptr<player::PlayerSimServer> robot;
  ASSERT_TRUE(player::PlayerSimServer::Start(
                  {}, [] { return player::MakeSimulatorSource(core::sim::CaseStudyOne(), {}, 1); }, &robot)
                  .ok());
  ASSERT_TRUE(client.Connect("127.0.0.1", robot->port(), std::chrono::milliseconds(2000)).ok());
  std::string driver;
  EXPECT_EQ(client.Subscribe(player::kInterfaceLaser, 3, &driver).code(),
            core::StatusCode::kFailedPrecondition);  // Player answers RESP_NACK.
  ASSERT_TRUE(client.Subscribe(player::kInterfaceLaser, 0, &driver).ok());
  EXPECT_EQ(driver, "rspsim");
  player::Geometry geometry;
  ASSERT_TRUE(client.GetGeometry(player::kInterfaceLaser, 0, &geometry).ok());
  EXPECT_DOUBLE_EQ(geometry.pose[0], 0.1);  // Case Study One's laser mount.
  ASSERT_TRUE(client.SetDataMode(player::kDataModePull).ok());
  std::vector<player::PlayerMessage> round;
  ASSERT_TRUE(client.Pull(&round).ok());
  for (const auto& message : round) EXPECT_EQ(message.header.address.interface, player::kInterfaceLaser);
}

}  // namespace
}  // namespace rsp
