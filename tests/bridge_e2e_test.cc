// The bridge end to end: Player-protocol simulated robot -> rsp-player-bridge -> rsp-server, on
// loopback with port 0 everywhere, checked against the simulator's ground truth.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <future>
#include <limits>
#include <map>
#include <optional>

#include "clients/lib/link_emulator.h"
#include "clients/lib/rsp_client.h"
#include "clients/player/bridge.h"
#include "clients/player/player_client.h"
#include "clients/player/player_log.h"
#include "clients/player/player_sim_server.h"
#include "core/pipeline/team_pipeline.h"
#include "core/sim/scenario.h"
#include "proto/config_file.h"
#include "server/rsp_server.h"
#include "tests/support/team_run.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;

struct Truth {
  core::Pose2 final_pose;
  uint64_t odometry = 0, scans = 0;
};

Truth SimulatedTruth(const core::Scenario& scenario, uint64_t seed,
                     const core::SimulatorOptions& options = {}) {
  core::Simulator simulator(scenario, options, seed);
  core::SimulationStep step;
  Truth truth;
  while (simulator.Next(&step)) {
    truth.final_pose = step.true_pose;
    ++truth.odometry;
    truth.scans += step.scan.has_value();
  }
  return truth;
}

// Writes the simulated robot's run as a Player writelog 0.3.0 file, laser geometry first. With
// `bright`, every return inside the laser's range reads intensity 1 (a retro-reflective world).
void WriteSimulatedLog(const core::Scenario& scenario, uint64_t seed, const std::string& path,
                       bool bright = false) {
  auto source = clients::MakeSimulatorSource(scenario, {}, seed);
  std::ofstream out(path);
  clients::PlayerLogWriter writer(&out, "3.1.1-rsp-sim");
  clients::LogEntry geometry;
  geometry.time = 1.7e9;
  geometry.address.interface = clients::kInterfaceLaser;
  geometry.type = clients::kResponseAck;
  geometry.subtype = clients::kRequestGetGeometry;
  geometry.payload = source->geometry(clients::kInterfaceLaser);
  writer.Write(geometry);
  clients::SourceMessage message;
  while (source->Next(&message)) {
    clients::LogEntry entry;
    ASSERT_TRUE(clients::ToLogEntry(message, 1.7e9, &entry).ok());
    if (auto* scan = std::get_if<clients::LaserScanData>(&entry.payload); scan && bright) {
      scan->intensity.clear();
      for (const float range : scan->ranges) {
        scan->intensity.push_back(range < scenario.laser.max_range_m ? 1 : 0);
      }
    }
    writer.Write(entry);
  }
}

// Two maps with the same landmarks, position by position: within `tolerance` metres, or, for
// a tolerance of 0, bit for bit (pose included).
void ExpectSameMap(const pb::MapResponse& actual, const pb::MapResponse& expected,
                   double tolerance) {
  if (tolerance == 0.0) {
    EXPECT_EQ(actual.pose().SerializeAsString(), expected.pose().SerializeAsString());
  }
  ASSERT_EQ(actual.landmarks_size(), expected.landmarks_size());
  for (int k = 0; k < expected.landmarks_size(); ++k) {
    if (tolerance == 0.0) {
      EXPECT_EQ(actual.landmarks(k).SerializeAsString(), expected.landmarks(k).SerializeAsString());
    } else {
      EXPECT_NEAR(actual.landmarks(k).x(), expected.landmarks(k).x(), tolerance);
      EXPECT_NEAR(actual.landmarks(k).y(), expected.landmarks(k).y(), tolerance);
    }
  }
}

class BridgeE2eTest : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.listen = "127.0.0.1:0";
    ASSERT_TRUE(server::RspServer::Start(options, &server_).ok());
    scenario_ = core::CaseStudyOne();
    scenario_.laps = 2;
  }

  void StartRobot(double speed, bool one_robot = false) {
    clients::PlayerSimOptions options;
    options.speed = speed;
    options.one_robot = one_robot;
    if (one_robot) options.start_delay_s = 0.02;  // Short outages: a reconnect is quick.
    ASSERT_TRUE(
        clients::PlayerSimServer::Start(
            options, [this] { return clients::MakeSimulatorSource(scenario_, {}, 3); }, &robot_)
            .ok());
  }

  clients::BridgeOptions Options(const std::string& session, bool pull) {
    clients::BridgeOptions options;
    options.player_port = robot_->port();
    options.pull = pull;
    options.server = "127.0.0.1:" + std::to_string(server_->port());
    options.session_id = session;
    options.player_timeout_ms = 2000;
    EXPECT_TRUE(
        proto::LoadConfigFile(std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto",
                              &options.config)
            .ok());
    options.config.mutable_laser()->clear_robot_t_sensor();  // Taken from Player's geometry.
    options.initial_x = scenario_.initial_pose.x;
    options.initial_y = scenario_.initial_pose.y;
    return options;
  }

  // The session's map as the server holds it now.
  grpc::Status GetMap(const std::string& session, pb::MapResponse* map) {
    clients::SlamClient client(
        clients::MakeChannel("127.0.0.1:" + std::to_string(server_->port())));
    return client.GetMap(session, map);
  }

  std::unique_ptr<server::RspServer> server_;
  std::unique_ptr<clients::PlayerSimServer> robot_;
  core::Scenario scenario_;
};

TEST_P(BridgeE2eTest, StreamsTheWholeRunAndTheSessionMapsEveryPost) {
  const bool pull = GetParam();
  // PULL is paced like a real robot (Player drops DATA past 1024 queued messages per client);
  // PUSH goes as fast as the socket takes it.
  if (pull) scenario_.laps = 1;
  StartRobot(pull ? 10.0 : 0.0);
  clients::BridgeReport report;
  std::atomic<int> estimates{0};
  const core::Status status = clients::RunBridge(
      Options("bridged", pull), &report, {}, [&](const clients::BridgeEstimate&) { ++estimates; });
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_GT(estimates, 10);  // The bridge watched its session's updates come back.
  EXPECT_EQ(report.robot_geometry.size[0], 0.38);  // position2d geometry: the P3-DX footprint.
  EXPECT_EQ(report.robot_geometry.size[1], 0.45);
  const Truth truth = SimulatedTruth(scenario_, 3);
  EXPECT_EQ(report.odometry, truth.odometry);
  EXPECT_EQ(report.scans, truth.scans);
  EXPECT_EQ(report.rejected, 0u);
  EXPECT_FALSE(report.player_lost_data()) << clients::DescribePlayerLoss(report);
  EXPECT_EQ(report.player_version, "3.1.1-rsp-sim");

  pb::MapResponse map;
  ASSERT_TRUE(GetMap("bridged", &map).ok());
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
  for (const auto& landmark : map.landmarks())
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  EXPECT_EQ(confirmed, 10);
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.final_pose.x,
                       map.pose().pose().y() - truth.final_pose.y),
            0.05);
  // The last estimate the bridge got back is the session's final one.
  EXPECT_EQ(report.estimate.applied_messages, map.applied_messages());
  EXPECT_EQ(report.estimate.pose.x, map.pose().pose().x());
  EXPECT_EQ(report.estimate.pose.y, map.pose().pose().y());
  EXPECT_EQ(report.estimate.confirmed_landmarks, 10);
  std::printf("%s: %llu odometry + %llu scans, %.1f KB per robot second\n", pull ? "PULL" : "PUSH",
              static_cast<unsigned long long>(report.odometry),
              static_cast<unsigned long long>(report.scans),
              report.bytes_sent / 1e3 / report.robot_seconds);
}

TEST_F(BridgeE2eTest, BandwidthModeSendsObservationsAFractionOfTheBytesAndMapsTheSame) {
  StartRobot(0.0);
  clients::BridgeReport raw, extracted;
  ASSERT_TRUE(clients::RunBridge(Options("raw", false), &raw).ok());
  clients::BridgeOptions options = Options("extracted", false);
  options.extract_on_robot = true;
  const core::Status status = clients::RunBridge(options, &extracted);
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
  pb::MapResponse raw_map, extracted_map;
  ASSERT_TRUE(GetMap("raw", &raw_map).ok());
  ASSERT_TRUE(GetMap("extracted", &extracted_map).ok());
  ExpectSameMap(extracted_map, raw_map, 1e-3);
}

TEST_F(BridgeE2eTest, OverASlowJitteryLinkThatKeepsDroppingTheMapEqualsTheCleanLinks) {
  StartRobot(0.0);
  clients::BridgeReport clean, lossy;
  ASSERT_TRUE(clients::RunBridge(Options("clean", false), &clean).ok());
  // 5 ms + up to 5 ms of latency, 1 MB/s, and every connection cut every 0.6 s.
  std::unique_ptr<clients::LinkEmulator> link;
  ASSERT_TRUE(
      clients::LinkEmulator::Start({0.005, 0.005, 1e6, 0.6, 7}, "127.0.0.1", server_->port(), &link)
          .ok());
  clients::BridgeOptions options = Options("lossy", false);
  options.server = "127.0.0.1:" + std::to_string(link->port());
  const core::Status status = clients::RunBridge(options, &lossy);
  ASSERT_TRUE(status.ok()) << status.message();
  std::printf("%d cuts, %d reconnects, %.1f s over the link (%.1f s clean)\n", link->cuts(),
              lossy.reconnects, lossy.wall_seconds, clean.wall_seconds);
  EXPECT_GE(link->cuts(), 2);
  EXPECT_GE(lossy.reconnects, 1);
  pb::MapResponse clean_map, lossy_map;
  ASSERT_TRUE(GetMap("clean", &clean_map).ok());
  ASSERT_TRUE(GetMap("lossy", &lossy_map).ok());
  EXPECT_EQ(lossy_map.applied_messages(), clean_map.applied_messages());  // None lost or doubled.
  ExpectSameMap(lossy_map, clean_map, 0.0);
}

// An outage of rsp-server (every connection cut, new ones refused for 1.5 s) does not stop the
// reading of Player: a Player queue of 100 messages at 4x real time (~440 a second) would
// overflow within a quarter second of waiting. Nothing is lost, none of it twice.
TEST_F(BridgeE2eTest, AServerOutageDoesNotStopTheReadingOfPlayer) {
  scenario_.laps = 1;
  clients::PlayerSimOptions sim;
  sim.speed = 4.0;
  sim.queue_capacity = 100;
  ASSERT_TRUE(clients::PlayerSimServer::Start(
                  sim, [this] { return clients::MakeSimulatorSource(scenario_, {}, 3); }, &robot_)
                  .ok());
  std::unique_ptr<clients::LinkEmulator> link;
  clients::LinkOptions cuts;
  cuts.cut_every_s = 3.0;
  cuts.cut_duration_s = 1.5;
  ASSERT_TRUE(clients::LinkEmulator::Start(cuts, "127.0.0.1", server_->port(), &link).ok());
  clients::BridgeOptions options = Options("outage", /*pull=*/true);
  options.server = "127.0.0.1:" + std::to_string(link->port());
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(options, &report);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_GE(link->cuts(), 2);
  EXPECT_GE(report.reconnects, 2);
  EXPECT_FALSE(report.player_lost_data()) << clients::DescribePlayerLoss(report);
  const Truth truth = SimulatedTruth(scenario_, 3);
  EXPECT_EQ(report.odometry, truth.odometry);
  pb::MapResponse map;
  ASSERT_TRUE(GetMap("outage", &map).ok());
  EXPECT_EQ(map.applied_messages(), report.odometry + report.scans - report.scans_thinned);
}

TEST_F(BridgeE2eTest, ReadsTheLaserThroughTheRangerInterfaceToTheSameMap) {
  StartRobot(0.0);
  clients::BridgeReport laser, ranger;
  ASSERT_TRUE(clients::RunBridge(Options("laser", false), &laser).ok());
  clients::BridgeOptions options = Options("ranger", false);
  options.ranger = true;
  const core::Status status = clients::RunBridge(options, &ranger);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(ranger.scans, laser.scans);
  EXPECT_EQ(ranger.odometry, laser.odometry);
  pb::MapResponse laser_map, ranger_map;
  ASSERT_TRUE(GetMap("laser", &laser_map).ok());
  ASSERT_TRUE(GetMap("ranger", &ranger_map).ok());
  // The same beams (float ranges carried as doubles), the same scan geometry and mount.
  ExpectSameMap(ranger_map, laser_map, 0.0);
}

TEST_F(BridgeE2eTest, ReplaysAPlayerLogAsFastAsAcknowledgedAndAtAMultipleOfItsRate) {
  // The same robot once through rsp-player-sim, once from its writelog file: the same map.
  StartRobot(0.0);
  clients::BridgeReport live, fast, paced;
  ASSERT_TRUE(clients::RunBridge(Options("live", false), &live).ok());
  const std::string path = ::testing::TempDir() + "/rsp_bridge_replay.log";
  WriteSimulatedLog(scenario_, 3, path);
  clients::BridgeOptions options = Options("fast", false);
  options.log_path = path;
  options.log_speed = 0.0;
  options.max_unacked = 64;  // Paced by the server's acknowledgements.
  core::Status status = clients::RunBridge(options, &fast);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(fast.odometry, live.odometry);
  EXPECT_EQ(fast.scans, live.scans);
  EXPECT_EQ(fast.scans_thinned, 0u);
  EXPECT_EQ(fast.player_version, "3.1.1-rsp-sim");
  pb::MapResponse live_map, fast_map;
  ASSERT_TRUE(GetMap("live", &live_map).ok());
  ASSERT_TRUE(GetMap("fast", &fast_map).ok());
  EXPECT_EQ(fast_map.applied_messages(), live_map.applied_messages());
  ExpectSameMap(fast_map, live_map, 1e-4);  // The log rounds its text.
  // At 40x the recorded rate the replay takes at least its duration / 40.
  options.session_id = "paced";
  options.log_speed = 40.0;
  status = clients::RunBridge(options, &paced);
  ASSERT_TRUE(status.ok()) << status.message();
  std::printf("replay: %.1f s of robot time in %.2f s as fast as acked, %.2f s at 40x\n",
              fast.robot_seconds, fast.wall_seconds, paced.wall_seconds);
  EXPECT_GE(paced.wall_seconds, 0.95 * fast.robot_seconds / 40.0);
  EXPECT_EQ(paced.odometry, live.odometry);
  options.log_path = path + ".missing";
  options.session_id = "missing";
  status = clients::RunBridge(options, &paced);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find(".missing"), std::string::npos) << status.message();
  std::remove(path.c_str());
}

// Player's laser intensities, through a writelog, the bridge and the server, to a session that
// finds reflectors: every post of a retro-reflective world is mapped once, near where the
// cylinder session maps it; the same log with dim returns maps none.
TEST_F(BridgeE2eTest, LaserIntensitiesReachASessionThatMapsReflectors) {
  StartRobot(0.0);
  clients::BridgeReport cylinders, bright, dim;
  ASSERT_TRUE(clients::RunBridge(Options("cylinders", false), &cylinders).ok());
  const std::string bright_path = ::testing::TempDir() + "/rsp_bridge_bright.log";
  const std::string dim_path = ::testing::TempDir() + "/rsp_bridge_dim.log";
  WriteSimulatedLog(scenario_, 3, bright_path, /*bright=*/true);
  WriteSimulatedLog(scenario_, 3, dim_path);
  clients::BridgeOptions options = Options("bright", false);
  options.config.clear_extractors();
  auto* reflectors = options.config.add_extractors()->mutable_reflectors();
  reflectors->set_max_width_m(0.15);         // The posts are 0.1 m across.
  reflectors->set_reflector_radius_m(0.05);  // Their centre is a radius behind the surface.
  reflectors->set_min_points(3);
  options.log_path = bright_path;
  options.log_speed = 0.0;
  core::Status status = clients::RunBridge(options, &bright);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(bright.rejected, 0u);
  options.session_id = "dim";
  options.log_path = dim_path;
  ASSERT_TRUE(clients::RunBridge(options, &dim).ok());
  EXPECT_EQ(dim.rejected, 0u);
  EXPECT_EQ(dim.estimate.confirmed_landmarks, 0);

  pb::MapResponse cylinder_map, bright_map;
  ASSERT_TRUE(GetMap("cylinders", &cylinder_map).ok());
  ASSERT_TRUE(GetMap("bright", &bright_map).ok());
  std::vector<Eigen::Vector2d> posts, beacons;
  for (const auto& l : cylinder_map.landmarks()) {
    if (l.status() == pb::LANDMARK_CONFIRMED) posts.emplace_back(l.x(), l.y());
  }
  for (const auto& l : bright_map.landmarks()) {
    if (l.status() == pb::LANDMARK_CONFIRMED) beacons.emplace_back(l.x(), l.y());
  }
  ASSERT_EQ(posts.size(), 10u);
  ASSERT_EQ(beacons.size(), posts.size());
  for (const auto& post : posts) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& beacon : beacons) nearest = std::min(nearest, (beacon - post).norm());
    // Two independent runs, and the beacon model (mean range plus a radius) is not a circle
    // fit: measured 0.01-0.05 m apart.
    EXPECT_LT(nearest, 0.06);
  }
  std::remove(bright_path.c_str());
  std::remove(dim_path.c_str());
}

TEST_F(BridgeE2eTest, OnALinkSlowerThanTheDataScansAreThinnedAndNoOdometryIsLost) {
  // Real time at 4x (raw: ~100 KB/s, odometry alone ~30 KB/s framed) over a 60 KB/s link, with
  // room for 300 messages:
  // the bridge sends every odometry sample and thins the scans.
  scenario_.laps = 1;
  StartRobot(4.0);
  std::unique_ptr<clients::LinkEmulator> link;
  ASSERT_TRUE(
      clients::LinkEmulator::Start({0.002, 0.0, 60e3, 0.0, 1}, "127.0.0.1", server_->port(), &link)
          .ok());
  clients::BridgeOptions options = Options("thin", true);
  options.server = "127.0.0.1:" + std::to_string(link->port());
  options.max_unacked = 300;
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(options, &report);
  ASSERT_TRUE(status.ok()) << status.message();
  const Truth truth = SimulatedTruth(scenario_, 3);
  std::printf("thinned %llu of %llu scans, %llu dropped by Player, %.1f s\n",
              static_cast<unsigned long long>(report.scans_thinned),
              static_cast<unsigned long long>(report.scans),
              static_cast<unsigned long long>(report.odometry_missing + report.scans_missing),
              report.wall_seconds);
  EXPECT_GT(report.scans_thinned, report.scans / 4);
  EXPECT_LT(report.scans_thinned, report.scans);
  EXPECT_FALSE(report.player_lost_data())  // The bridge kept reading Player: nothing lost.
      << clients::DescribePlayerLoss(report);
  EXPECT_EQ(report.odometry, truth.odometry);
  pb::MapResponse map;
  ASSERT_TRUE(GetMap("thin", &map).ok());
  // Everything the bridge sent was applied: all odometry, the scans it did not thin.
  EXPECT_EQ(map.applied_messages(), report.odometry + report.scans - report.scans_thinned);
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.final_pose.x,
                       map.pose().pose().y() - truth.final_pose.y),
            0.1);
}

TEST_F(BridgeE2eTest, ReconnectsAndResubscribesWhenThePlayerLinkDrops) {
  // One robot (as a real Player server has), running at 4x real time behind a link cut every
  // 2.5 s: the bridge reconnects, resubscribes and streams the rest of the run. What the robot
  // sent while the link was down is lost; odometry poses are absolute, so a gap becomes one
  // longer motion step.
  scenario_.laps = 1;
  StartRobot(4.0, /*one_robot=*/true);
  std::unique_ptr<clients::LinkEmulator> link;
  ASSERT_TRUE(
      clients::LinkEmulator::Start({0.0, 0.0, 0.0, 2.5, 3}, "127.0.0.1", robot_->port(), &link)
          .ok());
  clients::BridgeOptions options = Options("replugged", true);
  options.player_port = link->port();
  options.player_timeout_ms = 500;
  options.player_reconnect_s = 1.5;
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(options, &report);
  ASSERT_TRUE(status.ok()) << status.message();
  const Truth truth = SimulatedTruth(scenario_, 3);
  std::printf("%d cuts, %d Player reconnects, %llu of %llu odometry samples, %.1f s\n",
              link->cuts(), report.player_reconnects,
              static_cast<unsigned long long>(report.odometry),
              static_cast<unsigned long long>(truth.odometry), report.wall_seconds);
  EXPECT_GE(link->cuts(), 2);
  EXPECT_GE(report.player_reconnects, 2);
  EXPECT_LT(report.odometry, truth.odometry);
  EXPECT_GT(report.odometry, truth.odometry / 2);
  pb::MapResponse map;
  ASSERT_TRUE(GetMap("replugged", &map).ok());
  EXPECT_EQ(map.applied_messages(), report.odometry + report.scans);
  int confirmed = 0;
  for (const auto& landmark : map.landmarks())
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  EXPECT_EQ(confirmed, 10);
  EXPECT_LT(std::hypot(map.pose().pose().x() - truth.final_pose.x,
                       map.pose().pose().y() - truth.final_pose.y),
            0.05);
}

TEST_P(BridgeE2eTest, APlayerServerThatGoesSilentIsDetectedWithinTheTimeout) {
  // Connected and subscribed, and then nothing: the end of a readlog replay, a hung robot.
  const bool pull = GetParam();
  scenario_.laps = 1;
  clients::PlayerSimOptions sim;
  sim.speed = 10.0;
  sim.silent_after_s = 2.0;
  ASSERT_TRUE(clients::PlayerSimServer::Start(
                  sim, [this] { return clients::MakeSimulatorSource(scenario_, {}, 3); }, &robot_)
                  .ok());
  clients::BridgeOptions options = Options("hung", pull);
  options.player_timeout_ms = 300;
  clients::BridgeReport report;
  auto run = std::async(std::launch::async, [&] { return clients::RunBridge(options, &report); });
  if (run.wait_for(std::chrono::seconds(20)) != std::future_status::ready) {
    robot_->Stop();  // Hangs up, so that the bridge returns and the test can end.
    run.wait();
    FAIL() << "the bridge still waited for a silent Player server after 20 s";
  }
  const core::Status status = run.get();
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(report.end, clients::BridgeEnd::kPlayerSilent) << report.end_reason;
  EXPECT_GT(report.robot_seconds, 1.8);  // All that came before the silence was streamed.
  EXPECT_LT(report.robot_seconds, 2.01);
  EXPECT_LT(report.wall_seconds, 5.0) << "2 s of robot time at 10x, then the 0.3 s timeout";
}

TEST_P(BridgeE2eTest, TheFirstScanArrivesWhenDataStartsAtTheFirstSubscription) {
  // Player's readlog starts playback when the first device is subscribed: the bridge takes
  // the laser first, so its first scan is not lost (a position2d pose missed meanwhile is
  // covered by the next, absolute one).
  // With the laser in phase with odometry, a scan stamped 0 is due the moment data starts.
  scenario_.laps = 1;
  core::SimulatorOptions simulator;
  simulator.laser_phase_s = 0.0;
  clients::PlayerSimOptions sim;
  sim.speed = 10.0;
  sim.start_delay_s = 0.0;
  ASSERT_TRUE(
      clients::PlayerSimServer::Start(
          sim, [this, simulator] { return clients::MakeSimulatorSource(scenario_, simulator, 3); },
          &robot_)
          .ok());
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(Options("first-scan", GetParam()), &report);
  ASSERT_TRUE(status.ok()) << status.message();
  const Truth truth = SimulatedTruth(scenario_, 3, simulator);
  EXPECT_EQ(report.scans, truth.scans);
  EXPECT_GE(report.odometry + 3, truth.odometry);
}

// A laser that does not match the session's config (513 beams against 361): every scan is
// rejected, and the report says so and why (rsp-player-bridge then exits 5).
TEST_F(BridgeE2eTest, ScansThatDoNotMatchTheConfigAreCountedWithTheFirstReason) {
  scenario_.laps = 1;
  StartRobot(0.0);
  clients::BridgeOptions options = Options("mismatch", /*pull=*/true);
  options.config.mutable_laser()->set_beam_count(361);
  options.config.mutable_laser()->set_angular_resolution_rad(M_PI / 360.0);
  options.allow_loss = true;  // As fast as it goes, Player's queue may overflow: not the point.
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(options, &report);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(report.end, clients::BridgeEnd::kPlayerClosed) << report.end_reason;
  ASSERT_GT(report.scans, 0u);
  EXPECT_EQ(report.scans_rejected, report.scans - report.scans_thinned);
  EXPECT_EQ(report.rejected, report.scans_rejected) << "odometry is applied";
  EXPECT_NE(report.first_rejection.find("513"), std::string::npos) << report.first_rejection;
}

TEST_F(BridgeE2eTest, PullLossFailsTheRunUnlessAllowedAndTheSessionKeepsTheRest) {
  // As fast as the simulator goes, into a queue of 4: it overflows between rounds, every run.
  scenario_.laps = 1;
  clients::PlayerSimOptions sim;
  sim.speed = 0.0;
  sim.queue_capacity = 4;
  ASSERT_TRUE(clients::PlayerSimServer::Start(
                  sim, [this] { return clients::MakeSimulatorSource(scenario_, {}, 3); }, &robot_)
                  .ok());
  clients::BridgeReport report;
  const core::Status lost = clients::RunBridge(Options("lossy", /*pull=*/true), &report);
  EXPECT_EQ(lost.code(), core::StatusCode::kDataLoss) << lost.message();
  EXPECT_GT(report.player_overflows, 0u);
  // Player says only that it dropped (a bool): the gaps count how much. What they can see is
  // what the source sent up to the last message the bridge got (a loss after it leaves no gap).
  uint64_t sent = 0;
  const auto source = clients::MakeSimulatorSource(scenario_, {}, 3);
  clients::SourceMessage message;
  std::optional<double> first;
  while (source->Next(&message)) {
    if (!first) first = message.time;
    if (message.time > *first + report.robot_seconds + 1e-6) break;
    sent += message.interface == clients::kInterfacePosition2d;
  }
  ASSERT_GT(sent, report.odometry);
  EXPECT_NEAR(static_cast<double>(report.odometry_missing),
              static_cast<double>(sent - report.odometry), 2.0)
      << "the gaps' count against what the simulator sent and the bridge did not get";
  EXPECT_NE(lost.message().find(std::to_string(report.odometry_missing + report.scans_missing)),
            std::string::npos)
      << lost.message();
  EXPECT_NE(lost.message().find("OVERFLOW"), std::string::npos) << lost.message();
  pb::MapResponse map;
  ASSERT_TRUE(GetMap("lossy", &map).ok());
  EXPECT_EQ(map.applied_messages(), report.odometry + report.scans) << "the rest all arrived";

  clients::BridgeOptions allowed = Options("lossy-allowed", /*pull=*/true);
  allowed.allow_loss = true;
  const core::Status status = clients::RunBridge(allowed, &report);
  EXPECT_TRUE(status.ok()) << status.message();
  EXPECT_TRUE(report.player_lost_data());
}

// A source that loses the messages [first, first + count) without a word, as Player does in
// PUSH mode when a client's queue is full (there is no SYNCH to say so).
class HoleSource : public clients::DataSource {
 public:
  HoleSource(std::unique_ptr<clients::DataSource> source, uint64_t first, uint64_t count,
             std::map<uint16_t, uint64_t>* lost)
      : source_(std::move(source)), first_(first), count_(count), lost_(lost) {}
  bool Next(clients::SourceMessage* message) override {
    for (;;) {
      if (!source_->Next(message)) return false;
      const uint64_t index = index_++;
      if (index < first_ || index >= first_ + count_) return true;
      ++(*lost_)[message->interface];
    }
  }
  clients::Geometry geometry(uint16_t interface) const override {
    return source_->geometry(interface);
  }
  clients::RangerConfig ranger_config() const override { return source_->ranger_config(); }

 private:
  std::unique_ptr<clients::DataSource> source_;
  const uint64_t first_, count_;
  std::map<uint16_t, uint64_t>* lost_;
  uint64_t index_ = 0;
};

TEST_P(BridgeE2eTest, DataPlayerLostWithoutAWordIsCountedFromTheGapsAndFailsTheRun) {
  scenario_.laps = 1;
  clients::PlayerSimOptions sim;
  sim.speed = GetParam() ? 10.0 : 0.0;  // PULL paced (no OVERFLOW), PUSH as fast as it goes.
  std::map<uint16_t, uint64_t> lost;
  ASSERT_TRUE(clients::PlayerSimServer::Start(
                  sim,
                  [&] {
                    return std::make_unique<HoleSource>(
                        clients::MakeSimulatorSource(scenario_, {}, 3), 400, 328, &lost);
                  },
                  &robot_)
                  .ok());
  clients::BridgeReport report;
  const core::Status status = clients::RunBridge(Options("holes", GetParam()), &report);
  EXPECT_EQ(status.code(), core::StatusCode::kDataLoss) << status.message();
  robot_.reset();  // Its data threads have ended: `lost` is whole.
  EXPECT_EQ(report.player_overflows, 0u);
  ASSERT_GT(lost[clients::kInterfaceLaser], 0u);
  EXPECT_EQ(report.odometry_missing, lost[clients::kInterfacePosition2d]);
  EXPECT_EQ(report.scans_missing, lost[clients::kInterfaceLaser]);
  EXPECT_NE(status.message().find("328 messages missing"), std::string::npos) << status.message();
}

INSTANTIATE_TEST_SUITE_P(DataModes, BridgeE2eTest, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Pull" : "Push"; });

TEST(PlayerClientTest, ReportsAnAbsentServerAndAnUnknownDevice) {
  clients::PlayerClient client;
  // A port nothing listens on: take one from a server that has stopped.
  uint16_t closed_port = 0;
  {
    std::unique_ptr<clients::PlayerSimServer> gone;
    ASSERT_TRUE(clients::PlayerSimServer::Start(
                    {}, [] { return nullptr; }, &gone)
                    .ok());
    closed_port = gone->port();
  }
  const core::Status absent =
      client.Connect("127.0.0.1", closed_port, std::chrono::milliseconds(500));
  EXPECT_EQ(absent.code(), core::StatusCode::kUnavailable);
  EXPECT_NE(absent.message().find(std::to_string(closed_port)), std::string::npos);

  std::unique_ptr<clients::PlayerSimServer> robot;
  ASSERT_TRUE(
      clients::PlayerSimServer::Start(
          {}, [] { return clients::MakeSimulatorSource(core::CaseStudyOne(), {}, 1); }, &robot)
          .ok());
  ASSERT_TRUE(client.Connect("127.0.0.1", robot->port(), std::chrono::milliseconds(2000)).ok());
  std::string driver;
  const core::Status missing = client.Subscribe(clients::kInterfaceLaser, 3, &driver);
  EXPECT_EQ(missing.code(), core::StatusCode::kNotFound);  // Player answers RESP_NACK.
  EXPECT_NE(missing.message().find("no laser:3 device"), std::string::npos) << missing.message();
  ASSERT_TRUE(client.Subscribe(clients::kInterfaceLaser, 0, &driver).ok());
  EXPECT_EQ(driver, "rspsim");
  clients::Geometry geometry;
  ASSERT_TRUE(client.GetGeometry(clients::kInterfaceLaser, 0, &geometry).ok());
  EXPECT_DOUBLE_EQ(geometry.pose[0], 0.1);  // Case Study One's laser mount.
  ASSERT_TRUE(client.SetDataMode(clients::kDataModePull).ok());
  std::vector<clients::PlayerMessage> round;
  ASSERT_TRUE(client.Pull(&round).ok());
  for (const auto& message : round)
    EXPECT_EQ(message.header.address.interface, clients::kInterfaceLaser);
}

// Two robots, each with its own Player server and bridge, into one team session: the first
// bridge creates it (--team-config), the other finds it there; each follows its own robot.
TEST(TeamBridgeE2eTest, TwoBridgesMapOneWorldAndEachGetsItsOwnRobotBack) {
  server::ServerOptions server_options;
  server_options.listen = "127.0.0.1:0";
  server_options.team_wait_ms = static_cast<int>(testing::Scaled(std::chrono::seconds(5)).count());
  std::unique_ptr<server::RspServer> server;
  ASSERT_TRUE(server::RspServer::Start(server_options, &server).ok());
  core::Scenario scenarios[2] = {Ahead(0.6), core::CaseStudyOne()};
  for (core::Scenario& scenario : scenarios) scenario.laps = 1;
  pb::TeamConfig team;
  for (const core::Scenario& scenario : scenarios) {
    proto::ToProto(scenario.initial_pose, team.add_robots()->mutable_initial_pose());
  }
  std::unique_ptr<clients::PlayerSimServer> robots[2];
  clients::BridgeOptions options[2];
  for (int r = 0; r < 2; ++r) {
    clients::PlayerSimOptions sim;
    sim.speed = 10.0;
    const uint64_t seed = 3 + r;
    ASSERT_TRUE(
        clients::PlayerSimServer::Start(
            sim,
            [&scenarios, r, seed] { return clients::MakeSimulatorSource(scenarios[r], {}, seed); },
            &robots[r])
            .ok());
    options[r].player_port = robots[r]->port();
    options[r].server = "127.0.0.1:" + std::to_string(server->port());
    options[r].session_id = "team";
    options[r].player_timeout_ms = 2000;
    ASSERT_TRUE(
        proto::LoadConfigFile(std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto",
                              &options[r].config)
            .ok());
    options[r].config.mutable_laser()->clear_robot_t_sensor();  // Player's laser geometry.
    options[r].team = team;
    options[r].robot_id = static_cast<uint32_t>(r);
    options[r].stream_id = "bridge-" + std::to_string(r);
    options[r].time_base = 1.7e9;  // The simulated Player servers' epoch: one clock.
  }
  clients::BridgeReport reports[2];
  std::atomic<int> own_frame_estimates{0};
  std::future<core::Status> runs[2];
  for (int r = 0; r < 2; ++r) {
    runs[r] = std::async(std::launch::async, [&, r] {
      return clients::RunBridge(options[r], &reports[r], {}, [&](const clients::BridgeEstimate& e) {
        own_frame_estimates += e.own_frame;
      });
    });
  }
  for (int r = 0; r < 2; ++r) {
    const core::Status status = runs[r].get();
    ASSERT_TRUE(status.ok()) << "robot " << r << ": " << status.message();
  }
  EXPECT_EQ(own_frame_estimates, 0) << "both starts are known";
  clients::SlamClient client(clients::MakeChannel(options[0].server));
  pb::MapResponse map;
  ASSERT_TRUE(client.GetMap("team", &map).ok());
  int confirmed = 0;
  for (const auto& landmark : map.landmarks())
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  EXPECT_EQ(confirmed, 10) << "one map of the ten posts from both robots";
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(reports[r].rejected, 0u) << reports[r].first_rejection;
    pb::PoseResponse pose;
    ASSERT_TRUE(client.GetPose("team", static_cast<uint32_t>(r), &pose).ok());
    // Each bridge's estimate is its own robot's, not the other's (robot 0 stands 0.6 m from
    // robot 1); the one that ended first moved a little after (the other's steps move it).
    EXPECT_LT(std::hypot(reports[r].estimate.pose.x - pose.pose().pose().x(),
                         reports[r].estimate.pose.y - pose.pose().pose().y()),
              0.01)
        << "robot " << r;
    EXPECT_GT(reports[r].estimate.sigma.x(), 0.0);
    const Truth truth = SimulatedTruth(scenarios[r], 3 + r);
    EXPECT_EQ(reports[r].odometry, truth.odometry);
    EXPECT_LT(std::hypot(pose.pose().pose().x() - truth.final_pose.x,
                         pose.pose().pose().y() - truth.final_pose.y),
              0.05)
        << "robot " << r;
  }
}

// Simulated robots behind Player, robot r driving scenarios[r] with seed 1 + r at 10x, and for
// each a bridge's options into team session `id` (robot r, one clock) with `config`.
struct PlayerTeam {
  std::vector<std::unique_ptr<clients::PlayerSimServer>> robots;
  std::vector<clients::BridgeOptions> bridges;
};

void StartPlayerTeam(const std::vector<core::Scenario>& scenarios, const std::string& id,
                     int server_port, const pb::SessionConfig& config, PlayerTeam* team) {
  for (size_t r = 0; r < scenarios.size(); ++r) {
    clients::PlayerSimOptions sim;
    sim.speed = 10.0;
    const core::Scenario scenario = scenarios[r];
    const uint64_t seed = 1 + r;
    team->robots.emplace_back();
    ASSERT_TRUE(clients::PlayerSimServer::Start(
                    sim,
                    [scenario, seed] { return clients::MakeSimulatorSource(scenario, {}, seed); },
                    &team->robots.back())
                    .ok());
    clients::BridgeOptions bridge;
    bridge.player_port = team->robots.back()->port();
    bridge.server = "127.0.0.1:" + std::to_string(server_port);
    bridge.session_id = id;
    bridge.player_timeout_ms = 2000;
    bridge.config = config;
    bridge.robot_id = static_cast<uint32_t>(r);
    bridge.stream_id = "bridge-" + std::to_string(r);
    bridge.time_base = 1.7e9;  // The simulated Player servers' epoch: one clock.
    team->bridges.push_back(bridge);
  }
}

// The shipped Pioneer config with the laser mount left to Player's geometry.
pb::SessionConfig PlayerPioneerConfig() {
  pb::SessionConfig config;
  EXPECT_TRUE(proto::LoadConfigFile(
                  std::string(RSP_SOURCE_DIR) + "/configs/pioneer_hokuyo.textproto", &config)
                  .ok());
  config.mutable_laser()->clear_robot_t_sensor();
  return config;
}

// A team session created with one robot; a second bridge joins it while it runs (--join, from
// its start in the team's frame), and both robots map the ten posts into one map.
TEST(TeamBridgeE2eTest, ABridgeJoinsARunningTeamAndBothMapOneWorld) {
  server::ServerOptions server_options;
  server_options.listen = "127.0.0.1:0";
  server_options.team_wait_ms = static_cast<int>(testing::Scaled(std::chrono::seconds(5)).count());
  std::unique_ptr<server::RspServer> server;
  ASSERT_TRUE(server::RspServer::Start(server_options, &server).ok());
  core::Scenario loop = core::CaseStudyOne();
  loop.laps = 1;
  const std::vector<core::Scenario> scenarios = core::SpreadAlongTheLoop(loop, 2);
  pb::TeamConfig team;  // Robot 0 only, with room for another.
  proto::ToProto(scenarios[0].initial_pose, team.add_robots()->mutable_initial_pose());
  team.set_max_robots(2);
  PlayerTeam players;
  StartPlayerTeam(scenarios, "joined", server->port(), PlayerPioneerConfig(), &players);
  std::vector<clients::BridgeOptions>& bridges = players.bridges;
  bridges[0].team = team;
  bridges[1].join = true;
  bridges[1].initial_x = scenarios[1].initial_pose.x;
  bridges[1].initial_y = scenarios[1].initial_pose.y;
  bridges[1].initial_theta = scenarios[1].initial_pose.theta;
  clients::BridgeReport reports[2];
  std::future<core::Status> first =
      std::async(std::launch::async, [&] { return clients::RunBridge(bridges[0], &reports[0]); });
  clients::SlamClient client(clients::MakeChannel(bridges[0].server));
  pb::Session session;
  ASSERT_TRUE(
      WaitFor([&] { return client.GetSession("joined", &session).ok(); }, std::chrono::seconds(10)))
      << "the first bridge made no session";
  const core::Status joined = clients::RunBridge(bridges[1], &reports[1]);
  ASSERT_TRUE(joined.ok()) << joined.message();
  const core::Status status = first.get();
  ASSERT_TRUE(status.ok()) << status.message();
  pb::StatsResponse stats;
  ASSERT_TRUE(client.GetStats("joined", &stats).ok());
  EXPECT_EQ(stats.team().robots_size(), 2);
  pb::MapResponse map;
  ASSERT_TRUE(client.GetMap("joined", &map).ok());
  EXPECT_EQ(map.landmarks_size(), 10);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(reports[r].rejected, 0u) << "robot " << r << ": " << reports[r].first_rejection;
    pb::PoseResponse pose;
    ASSERT_TRUE(client.GetPose("joined", static_cast<uint32_t>(r), &pose).ok());
    const Truth truth = SimulatedTruth(scenarios[r], 1 + r);
    EXPECT_LT(std::hypot(pose.pose().pose().x() - truth.final_pose.x,
                         pose.pose().pose().y() - truth.final_pose.y),
              0.05)
        << "robot " << r;
  }
  // A third bridge naming an id past the next is refused before it streams.
  clients::BridgeOptions beyond = bridges[1];
  beyond.robot_id = 5;
  clients::BridgeReport report;
  const core::Status refused = clients::RunBridge(beyond, &report);
  EXPECT_EQ(refused.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("the next to join is 2"), std::string::npos)
      << refused.message();
}

// Three rsp-player-sim robots spread along Case Study One's loop (rsp-player-sim --robots 3
// --robot K), three bridges, one team session: the map and every robot's pose are those of a
// TeamPipeline fed the same simulation in process. What differs is Player's wire (float
// ranges) and ties in time between robots (the server takes them as the streams come): 9 um
// seen, 0.1 mm allowed.
TEST(TeamBridgeE2eTest, ThreeBridgesMapWhatTheTeamMapsInProcess) {
  core::Scenario loop = core::CaseStudyOne();
  loop.laps = 1;
  const std::vector<core::Scenario> scenarios = core::SpreadAlongTheLoop(loop, 3);
  constexpr int kRobots = 3;
  const pb::SessionConfig config = PlayerPioneerConfig();

  // In process: the simulation, every robot's scan and odometry in time order.
  core::PipelineOptions options;
  ASSERT_TRUE(proto::FromProto(config, &options).ok());
  options.laser.robot_T_sensor = loop.laser.robot_T_sensor;
  std::vector<core::PoseEstimate> starts;
  std::vector<core::Simulator> simulators;
  for (int r = 0; r < kRobots; ++r) {
    starts.push_back({scenarios[r].initial_pose, Eigen::Matrix3d::Zero()});
    simulators.emplace_back(scenarios[r], core::SimulatorOptions{}, 1 + r);
  }
  std::unique_ptr<core::TeamPipeline> in_process;
  ASSERT_TRUE(core::TeamPipeline::Create(options, starts, &in_process).ok());
  for (bool any = true; any;) {
    any = false;
    for (int r = 0; r < kRobots; ++r) {
      core::SimulationStep step;
      if (!simulators[r].Next(&step)) continue;
      any = true;
      if (step.scan) {
        ASSERT_TRUE(in_process->AddScan(r, *step.scan).ok());
      }
      ASSERT_TRUE(in_process->AddOdometry(r, step.odometry).ok());
    }
  }
  in_process->Finish();

  // Through the service.
  server::ServerOptions server_options;
  server_options.listen = "127.0.0.1:0";
  server_options.team_wait_ms = static_cast<int>(testing::Scaled(std::chrono::seconds(5)).count());
  std::unique_ptr<server::RspServer> server;
  ASSERT_TRUE(server::RspServer::Start(server_options, &server).ok());
  pb::TeamConfig team;
  for (const core::Scenario& scenario : scenarios) {
    proto::ToProto(scenario.initial_pose, team.add_robots()->mutable_initial_pose());
  }
  PlayerTeam players;
  StartPlayerTeam(scenarios, "three", server->port(), config, &players);
  std::vector<clients::BridgeOptions>& bridges = players.bridges;
  for (clients::BridgeOptions& bridge : bridges) bridge.team = team;
  clients::BridgeReport reports[kRobots];
  std::future<core::Status> runs[kRobots];
  for (int r = 0; r < kRobots; ++r) {
    runs[r] = std::async(std::launch::async,
                         [&, r] { return clients::RunBridge(bridges[r], &reports[r]); });
  }
  for (int r = 0; r < kRobots; ++r) {
    const core::Status status = runs[r].get();
    ASSERT_TRUE(status.ok()) << "robot " << r << ": " << status.message();
    EXPECT_EQ(reports[r].rejected, 0u) << reports[r].first_rejection;
  }
  clients::SlamClient client(clients::MakeChannel(bridges[0].server));
  double worst_pose = 0.0, worst_landmark = 0.0;
  for (int r = 0; r < kRobots; ++r) {
    pb::PoseResponse pose;
    ASSERT_TRUE(client.GetPose("three", static_cast<uint32_t>(r), &pose).ok());
    const core::Pose2 expected = in_process->pose(r).pose;
    const double off =
        std::hypot(pose.pose().pose().x() - expected.x, pose.pose().pose().y() - expected.y);
    worst_pose = std::max(worst_pose, off);
    EXPECT_LT(off, 1e-4) << "robot " << r;
    EXPECT_LT(std::abs(core::WrapAngle(pose.pose().pose().theta() - expected.theta)), 1e-4)
        << "robot " << r;
  }
  pb::MapResponse map;
  ASSERT_TRUE(client.GetMap("three", &map).ok());
  const std::vector<core::LandmarkEstimate> expected = in_process->landmarks();
  ASSERT_EQ(map.landmarks_size(), static_cast<int>(expected.size()));
  for (const auto& landmark : map.landmarks()) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& other : expected) {
      nearest = std::min(nearest, std::hypot(landmark.x() - other.position.x(),
                                             landmark.y() - other.position.y()));
    }
    worst_landmark = std::max(worst_landmark, nearest);
    EXPECT_LT(nearest, 1e-4) << "landmark " << landmark.id();
  }
  std::printf("through three bridges against in process: poses %.2g m, landmarks %.2g m apart\n",
              worst_pose, worst_landmark);
}

}  // namespace
}  // namespace rsp::testing
