// End-to-end tests of rsp-server through the real gRPC stack on loopback (port 0).
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/support/byte_buffer.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "clients/eval/remote_experiment.h"
#include "clients/lib/rsp_client.h"
#include "core/eval/experiment.h"
#include "proto/config_file.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/rsp_server.h"
#include "server/storage/journal_file.h"
#include "tests/support/test_server.h"

namespace rsp::testing {
namespace {

namespace pb = ::rsp::v1;
using clients::MapWatcher;
using clients::SensorStreamer;
using clients::WatchedMap;
using testing::Scaled;
using testing::SimulatedMessages;
using testing::StreamAll;
using testing::TestServer;
using testing::WaitApplied;
using testing::WaitFor;

void ExpectSameMap(const pb::MapResponse& map, const WatchedMap& watched) {
  ASSERT_EQ(static_cast<size_t>(map.landmarks_size()), watched.landmarks.size());
  for (const auto& landmark : map.landmarks()) {
    const auto it = watched.landmarks.find(landmark.id());
    ASSERT_NE(it, watched.landmarks.end()) << "landmark " << landmark.id();
    EXPECT_EQ(it->second.position.x(), landmark.x());
    EXPECT_EQ(it->second.position.y(), landmark.y());
  }
  EXPECT_EQ(watched.pose.pose.x, map.pose().pose().x());
  EXPECT_EQ(watched.pose.pose.y, map.pose().pose().y());
  EXPECT_EQ(watched.pose.pose.theta, map.pose().pose().theta());
}

class RemoteExperimentTest : public ::testing::TestWithParam<core::Algorithm> {};

// Through the service, every algorithm gives bit for bit the in-process result (the particle
// filters included: their generator is seeded from the session config).
TEST_P(RemoteExperimentTest, RemoteExperimentEqualsTheInProcessOne) {
  server::ServerOptions options;
  options.watcher_queue_capacity = 1 << 20;  // Never conflate: every step is scored.
  TestServer server(options);
  core::Scenario scenario = core::CaseStudyOne();
  scenario.laps = 3;
  core::PipelineOptions pipeline = core::DefaultPipelineOptions(scenario);
  pipeline.algorithm = GetParam();
  pipeline.particles.seed = 11;
  // Calibration through the config, the filters and GetStats too; not for MPF, whose per-particle
  // calibration costs it the paper's 0.05 m here (0.070 m).
  const bool calibrating = GetParam() != core::Algorithm::kMpf;
  pipeline.calibration.odometry = calibrating;
  pipeline.calibration.range_bias = calibrating;
  core::ExperimentResult local, remote;
  ASSERT_TRUE(core::RunSimulatedExperiment(scenario, {}, pipeline, 4, &local).ok());
  clients::RemoteFacts facts;
  const core::Status status = clients::RunRemoteExperiment(
      {server.address(), "same", false, false}, scenario, {}, pipeline, 4, &remote, &facts);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(remote.trajectory.samples, local.trajectory.samples);
  EXPECT_EQ(remote.trajectory.mean_abs_error_m, local.trajectory.mean_abs_error_m);
  EXPECT_EQ(remote.trajectory.max_abs_error_m, local.trajectory.max_abs_error_m);
  EXPECT_EQ(remote.map.landmarks_matched, local.map.landmarks_matched);
  EXPECT_EQ(remote.map.max_error_m, local.map.max_error_m);
  EXPECT_EQ(remote.final_estimate.pose.pose.vector(), local.final_estimate.pose.pose.vector());
  ASSERT_EQ(remote.final_estimate.landmarks.size(), local.final_estimate.landmarks.size());
  for (size_t k = 0; k < local.final_estimate.landmarks.size(); ++k) {
    EXPECT_EQ(remote.final_estimate.landmarks[k].position,
              local.final_estimate.landmarks[k].position);
  }
  // The estimate's health and calibration, as GetStats reports them.
  EXPECT_EQ(remote.consistency.state, local.consistency.state);
  EXPECT_EQ(remote.consistency.reason, local.consistency.reason);
  EXPECT_EQ(remote.consistency.nis_mean, local.consistency.nis_mean);
  EXPECT_EQ(remote.consistency.recoveries, local.consistency.recoveries);
  EXPECT_EQ(remote.consistency.rejected_sightings, local.consistency.rejected_sightings);
  ASSERT_EQ(local.calibration.has_value(), calibrating);
  ASSERT_EQ(remote.calibration.has_value(), calibrating);
  if (calibrating) {
    EXPECT_EQ(remote.calibration->mean.odometry(), local.calibration->mean.odometry());
    EXPECT_EQ(remote.calibration->sigma, local.calibration->sigma);
  }
  EXPECT_NE(local.consistency.state, core::HealthState::kDiverged) << local.consistency.reason;
  EXPECT_LE(remote.trajectory.max_abs_error_m, 0.05);
  EXPECT_EQ(facts.conflated_updates, 0u);
  if (GetParam() == core::Algorithm::kEkf) {  // An old client's stream, one input a message.
    clients::RemoteOptions unbatched{server.address(), "unbatched", false, false};
    unbatched.batch_ms = std::chrono::milliseconds(0);
    core::ExperimentResult alone;
    ASSERT_TRUE(
        clients::RunRemoteExperiment(unbatched, scenario, {}, pipeline, 4, &alone, &facts).ok());
    EXPECT_EQ(alone.trajectory.mean_abs_error_m, local.trajectory.mean_abs_error_m);
    EXPECT_EQ(alone.final_estimate.pose.pose.vector(), local.final_estimate.pose.pose.vector());
  }
}

INSTANTIATE_TEST_SUITE_P(Algorithms, RemoteExperimentTest,
                         ::testing::Values(core::Algorithm::kEkf, core::Algorithm::kMpf,
                                           core::Algorithm::kFastSlam2, core::Algorithm::kSmoother),
                         [](const auto& info) { return core::AlgorithmName(info.param); });

TEST(ServerE2eTest, ARemoteSmootherRunScoresEveryScanTickThroughAConflatingWatcher) {
  // A watcher queue of one update: whenever the evaluation's watcher is behind, updates merge.
  // Before WatchRequest.every_pose the poses merged away were lost, and GetTrajectory could not
  // fill them for the smoother (its revisions keep keyframes only): `rsp-eval --scenario
  // case-study-one --laps 1 --algorithm smoother --server S` ended "DATA MISSING: scored 361 of
  // 425 scan ticks". Now the run scores every tick, bit for bit the in-process run.
  server::ServerOptions server_options;
  server_options.watcher_queue_capacity = 1;
  TestServer server(server_options);
  core::Scenario scenario = core::CaseStudyOne();
  scenario.laps = 1;
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = core::Algorithm::kSmoother;
  core::ExperimentResult local, remote;
  ASSERT_TRUE(core::RunSimulatedExperiment(scenario, {}, options, 1, &local).ok());
  clients::RemoteFacts facts;
  const core::Status status = clients::RunRemoteExperiment(
      {server.address(), "smoother", false, false}, scenario, {}, options, 1, &remote, &facts);
  ASSERT_TRUE(status.ok()) << status.message();
  std::printf("%llu updates conflated, %llu of %llu scan ticks scored\n",
              static_cast<unsigned long long>(facts.conflated_updates),
              static_cast<unsigned long long>(facts.expected_samples - facts.missed_samples),
              static_cast<unsigned long long>(facts.expected_samples));
  EXPECT_GT(facts.expected_samples, 400u);
  EXPECT_EQ(facts.missed_samples, 0u);
  EXPECT_EQ(facts.samples_from_trajectory, 0u);
  EXPECT_EQ(remote.trajectory.samples, local.trajectory.samples);
  EXPECT_EQ(remote.trajectory.mean_abs_error_m, local.trajectory.mean_abs_error_m);
}

TEST(ServerE2eTest, TwoSessionsWithDifferentConfigsRunAtOnce) {
  TestServer server;
  core::Scenario lab = core::CaseStudyOne(), loop = core::FourByFourLoop();
  lab.laps = 2;
  loop.laps = 2;
  core::ExperimentResult lab_result, loop_result;
  clients::RemoteFacts lab_facts, loop_facts;
  core::Status lab_status, loop_status;
  core::PipelineOptions lab_options = core::DefaultPipelineOptions(lab);
  lab_options.algorithm = core::Algorithm::kMpf;
  std::thread a([&] {
    lab_status = clients::RunRemoteExperiment({server.address(), "lab", false, true}, lab, {},
                                              lab_options, 1, &lab_result, &lab_facts);
  });
  std::thread b([&] {
    loop_status = clients::RunRemoteExperiment({server.address(), "loop", false, true}, loop, {},
                                               core::DefaultPipelineOptions(loop), 2, &loop_result,
                                               &loop_facts);
  });
  a.join();
  b.join();
  ASSERT_TRUE(lab_status.ok()) << lab_status.message();
  ASSERT_TRUE(loop_status.ok()) << loop_status.message();
  grpc::ClientContext context;
  pb::ListSessionsResponse list;
  ASSERT_TRUE(server.stub()->ListSessions(&context, {}, &list).ok());
  ASSERT_EQ(list.sessions_size(), 2);
  EXPECT_EQ(list.sessions(0).session_id(), "lab");
  EXPECT_DOUBLE_EQ(list.sessions(0).config().laser().max_range_m(), 1.0);
  EXPECT_DOUBLE_EQ(list.sessions(1).config().laser().max_range_m(), 1.5);
  EXPECT_EQ(list.sessions(0).config().algorithm(), pb::ALGORITHM_MPF);
  EXPECT_EQ(list.sessions(1).config().algorithm(), pb::ALGORITHM_EKF);
  for (const char* id : {"lab", "loop"}) {
    grpc::ClientContext stats_context;
    pb::GetStatsRequest request;
    request.set_session_id(id);
    pb::StatsResponse stats;
    ASSERT_TRUE(server.stub()->GetStats(&stats_context, request, &stats).ok());
    // Only the particle filter has an effective sample size, within [1, N_L].
    EXPECT_EQ(stats.has_effective_sample_size(), std::string(id) == "lab");
    EXPECT_EQ(stats.has_pose_particles(), std::string(id) == "lab");
    if (stats.has_pose_particles()) {
      EXPECT_EQ(stats.pose_particles(), 100);  // No budget.
    }
    if (stats.has_effective_sample_size()) {
      EXPECT_GE(stats.effective_sample_size(), 1.0);
      EXPECT_LE(stats.effective_sample_size(), 100.0 + 1e-9);
    }
  }
  EXPECT_EQ(lab_result.map.landmarks_matched, 10);
  EXPECT_EQ(loop_result.map.landmarks_matched, 10);
  EXPECT_LE(lab_result.trajectory.max_abs_error_m, 0.05);
  EXPECT_LE(loop_result.trajectory.max_abs_error_m, 0.08);
  EXPECT_TRUE(server.Delete("lab").ok());
  EXPECT_TRUE(server.Delete("loop").ok());
}

TEST(ServerE2eTest, ThreeWatchersSeeTheSameFinalMap) {
  TestServer server;
  ASSERT_TRUE(server.Create("watched").ok());
  std::vector<std::unique_ptr<MapWatcher>> watchers;
  std::vector<std::thread> threads;
  std::vector<grpc::Status> statuses(3);
  for (int k = 0; k < 3; ++k) {
    watchers.push_back(std::make_unique<MapWatcher>(server.channel(), "watched"));
    threads.emplace_back([&, k] { statuses[k] = watchers[k]->Run(); });
  }
  const auto messages = SimulatedMessages(60.0);
  StreamAll(&server, "watched", messages);
  const pb::MapResponse map = WaitApplied(&server, "watched", messages.size());
  ASSERT_GT(map.landmarks_size(), 3);
  ASSERT_TRUE(server.Delete("watched").ok());  // Sends the final update.
  for (int k = 0; k < 3; ++k) {
    threads[k].join();
    EXPECT_TRUE(statuses[k].ok()) << statuses[k].error_message();
    EXPECT_TRUE(watchers[k]->map().final);
    ExpectSameMap(map, watchers[k]->map());
  }
}

// A watcher that asks for at most R updates a second gets no more, and what was merged into
// them still makes the same final map as a watcher of every step.
TEST(ServerE2eTest, APacedWatcherGetsAtMostItsRateAndTheSameFinalMap) {
  TestServer server;
  ASSERT_TRUE(server.Create("paced").ok());
  constexpr double kRateHz = 20.0;
  MapWatcher every_step(server.channel(), "paced");
  MapWatcher paced(server.channel(), "paced");
  paced.LimitUpdateRate(kRateHz);
  // One update a thousand seconds: its bucket's two, then the final at once when deleted.
  MapWatcher seldom(server.channel(), "paced");
  seldom.LimitUpdateRate(0.001);
  grpc::Status every_status, paced_status, seldom_status;
  const auto start = std::chrono::steady_clock::now();
  std::thread every_thread([&] { every_status = every_step.Run(); });
  std::thread paced_thread([&] { paced_status = paced.Run(); });
  std::thread seldom_thread([&] { seldom_status = seldom.Run(); });
  const auto messages = SimulatedMessages(60.0);
  StreamAll(&server, "paced", messages);
  const pb::MapResponse map = WaitApplied(&server, "paced", messages.size());
  ASSERT_GT(map.landmarks_size(), 3);
  ASSERT_TRUE(server.Delete("paced").ok());
  every_thread.join();
  paced_thread.join();
  seldom_thread.join();
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(every_status.ok()) << every_status.error_message();
  ASSERT_TRUE(paced_status.ok()) << paced_status.error_message();
  ExpectSameMap(map, every_step.map());
  ExpectSameMap(map, paced.map());
  EXPECT_TRUE(paced.map().final);
  ASSERT_TRUE(seldom_status.ok()) << seldom_status.error_message();
  ExpectSameMap(map, seldom.map());
  EXPECT_TRUE(seldom.map().final);
  EXPECT_LE(seldom.map().updates, 3);
  // A bucket of two updates, refilled at the rate: at most 2 + R * t in t seconds.
  EXPECT_LE(paced.map().updates, 2 + static_cast<int64_t>(std::ceil(kRateHz * wall_s)))
      << "over " << wall_s << " s";
  EXPECT_GT(every_step.map().updates, 4 * paced.map().updates) << "the pacing merged nothing";
  EXPECT_GT(paced.map().conflated_updates, 0u);
  ASSERT_TRUE(server.Create("bounded").ok());
  for (const double rate : {-1.0, 1e6, std::nan("")}) {  // Past the bound, or not a number.
    {
      grpc::ClientContext context;
      pb::WatchRequest request;
      request.set_session_id("bounded");
      request.set_max_update_rate_hz(rate);
      auto reader = server.stub()->Watch(&context, request);
      pb::Update update;
      EXPECT_FALSE(reader->Read(&update));
      const grpc::Status status = reader->Finish();
      EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << rate;
      EXPECT_NE(status.error_message().find("max_update_rate_hz"), std::string::npos);
    }
  }
}

TEST(ServerE2eTest, LateWatcherStartsFromASnapshotEqualToTheMapAtThatTime) {
  TestServer server;
  ASSERT_TRUE(server.Create("late").ok());
  const auto messages = SimulatedMessages(40.0);
  StreamAll(&server, "late", messages);
  const pb::MapResponse map = WaitApplied(&server, "late", messages.size());
  MapWatcher watcher(server.channel(), "late");
  pb::Update first;
  std::thread thread([&] {
    watcher.Run([&](const pb::Update& update, const WatchedMap&) {
      first = update;
      watcher.Cancel();
    });
  });
  thread.join();
  EXPECT_TRUE(first.snapshot());
  EXPECT_EQ(first.applied_messages(), map.applied_messages());
  ExpectSameMap(map, watcher.map());
  EXPECT_TRUE(server.Delete("late").ok());
}

TEST(ServerE2eTest, StalledWatcherNeitherBlocksIngestionNorOtherWatchers) {
  server::ServerOptions options;
  options.watcher_queue_capacity = 4;
  TestServer server(options);
  ASSERT_TRUE(server.Create("stalled").ok());
  // A watcher that reads one update and then stops reading: gRPC flow control backs up into
  // its server-side queue, which must conflate rather than hold the session's worker.
  grpc::ClientContext stalled_context;
  pb::WatchRequest request;
  request.set_session_id("stalled");
  auto stalled = server.stub()->Watch(&stalled_context, request);
  pb::Update update;
  ASSERT_TRUE(stalled->Read(&update));
  MapWatcher healthy(server.channel(), "stalled");
  std::thread healthy_thread([&] { healthy.Run(); });

  const auto messages = SimulatedMessages(200.0);  // ~22,000 messages, ~4,400 KB of scans.
  const auto start = std::chrono::steady_clock::now();
  StreamAll(&server, "stalled", messages);
  const pb::MapResponse map = WaitApplied(&server, "stalled", messages.size());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("ingested %zu messages in %.2f s with a stalled watcher\n", messages.size(), seconds);
  const pb::StatsResponse stats = server.Stats("stalled");
  EXPECT_EQ(stats.watchers(), 2);
  EXPECT_GT(stats.conflated_updates(), 0u);
  ASSERT_TRUE(server.Delete("stalled").ok());
  healthy_thread.join();
  ExpectSameMap(map, healthy.map());
  stalled_context.TryCancel();
  stalled->Finish();
}

TEST(ServerE2eTest, ResumingAfterCutLinksLosesAndDuplicatesNothing) {
  TestServer server;
  ASSERT_TRUE(server.Create("clean").ok());
  ASSERT_TRUE(server.Create("cut").ok());
  const auto messages = SimulatedMessages(60.0);
  StreamAll(&server, "clean", messages);
  SensorStreamer streamer(server.channel(), {"cut", "robot"});
  for (size_t k = 0; k < messages.size(); ++k) {
    ASSERT_TRUE(streamer.Send(messages[k]).ok());
    if (k % 1500 == 1499) streamer.BreakLink();  // Mid-stream, acks still in flight.
  }
  ASSERT_TRUE(streamer.Finish().ok());
  EXPECT_GE(streamer.reconnects(), 3);
  const pb::MapResponse clean = WaitApplied(&server, "clean", messages.size());
  const pb::MapResponse cut = WaitApplied(&server, "cut", messages.size());
  EXPECT_EQ(cut.applied_messages(), messages.size());  // Nothing lost, nothing twice.
  EXPECT_EQ(cut.SerializeAsString(), clean.SerializeAsString());
  std::printf("reconnects %d, duplicates skipped by the server %llu\n", streamer.reconnects(),
              static_cast<unsigned long long>(server.Stats("cut").duplicate_messages()));
}

// Links cut every few messages: each cut cancels a stream while the server may be between
// reading one message and asking for the next (a read started after the cancel's Finish made
// gRPC end the call twice: a use-after-free under AddressSanitizer). Still nothing lost.
TEST(ServerE2eTest, StreamsCutEveryFewMessagesEndCleanlyAndLoseNothing) {
  TestServer server;
  ASSERT_TRUE(server.Create("clean").ok());
  ASSERT_TRUE(server.Create("cut").ok());
  const auto messages = SimulatedMessages(20.0);
  StreamAll(&server, "clean", messages);
  clients::StreamerOptions options{"cut", "robot"};
  options.initial_backoff = std::chrono::milliseconds(1);
  options.max_backoff = std::chrono::milliseconds(1);
  SensorStreamer streamer(server.channel(), options);
  for (size_t k = 0; k < messages.size(); ++k) {
    ASSERT_TRUE(streamer.Send(messages[k]).ok()) << "message " << k;
    if (k % 37 == 36) streamer.BreakLink();
  }
  ASSERT_TRUE(streamer.Finish().ok());
  EXPECT_GE(streamer.reconnects(), 40);
  const pb::MapResponse clean = WaitApplied(&server, "clean", messages.size());
  const pb::MapResponse cut = WaitApplied(&server, "cut", messages.size());
  EXPECT_EQ(cut.SerializeAsString(), clean.SerializeAsString());
}

// max_reconnects bounds the attempts of one outage, not of the run: five outages of one attempt
// each go through with a bound of 2 (counted over the run, the third outage ended it).
TEST(ServerE2eTest, MaxReconnectsBoundsEachOutageNotTheRun) {
  TestServer server;
  ASSERT_TRUE(server.Create("clean").ok());
  ASSERT_TRUE(server.Create("cut").ok());
  const auto messages = SimulatedMessages(30.0);
  StreamAll(&server, "clean", messages);
  clients::StreamerOptions options{"cut", "robot"};
  options.max_reconnects = 2;
  SensorStreamer streamer(server.channel(), options);
  for (size_t k = 0; k < messages.size(); ++k) {
    ASSERT_TRUE(streamer.Send(messages[k]).ok()) << "message " << k;
    if (k % 500 == 499 && k < 2600) streamer.BreakLink();
  }
  ASSERT_TRUE(streamer.Finish().ok());
  EXPECT_GE(streamer.reconnects(), 5);
  const pb::MapResponse clean = WaitApplied(&server, "clean", messages.size());
  const pb::MapResponse cut = WaitApplied(&server, "cut", messages.size());
  EXPECT_EQ(cut.SerializeAsString(), clean.SerializeAsString());
}

// In process (so that the sanitizer stage covers it): a server on a data directory stopped
// half way and a new one on the same directory; the second half streams in, and the map is
// the uninterrupted run's. Oversized and undecodable inputs are journaled as rejected too.
TEST(ServerE2eTest, ADurableSessionOutlivesItsServerAndEndsAsAnUninterruptedRun) {
  char pattern[] = "/tmp/rsp_e2e_data.XXXXXX";
  const std::string dir = mkdtemp(pattern);
  server::ServerOptions options;
  options.data_dir = dir;
  options.snapshot_records = 700;
  const auto messages = SimulatedMessages(40.0);
  const size_t half = messages.size() / 2;
  pb::MapResponse reference;
  {
    TestServer plain;
    ASSERT_TRUE(plain.Create("s").ok());
    StreamAll(&plain, "s", messages);
    reference = WaitApplied(&plain, "s", messages.size());
  }
  {
    TestServer first(options);
    ASSERT_TRUE(first.Create("s").ok());
    SensorStreamer streamer(first.channel(), {"s", "robot"});
    for (size_t k = 0; k < half; ++k) ASSERT_TRUE(streamer.Send(messages[k]).ok());
    ASSERT_TRUE(streamer.Finish().ok());
  }
  {
    TestServer second(options);
    EXPECT_EQ(second.server()->restored().sessions, 1);
    EXPECT_TRUE(second.server()->restored().problems.empty());
    SensorStreamer streamer(second.channel(), {"s", "robot"});
    for (size_t k = half; k < messages.size(); ++k) {
      ASSERT_TRUE(streamer.Send(messages[k]).ok());
    }
    ASSERT_TRUE(streamer.Finish().ok());
    const pb::MapResponse map = WaitApplied(&second, "s", messages.size());
    EXPECT_EQ(map.SerializeAsString(), reference.SerializeAsString());
    // Deleted: its data goes with it.
    grpc::ClientContext context;
    pb::DeleteSessionRequest request;
    request.set_session_id("s");
    pb::DeleteSessionResponse response;
    ASSERT_TRUE(second.stub()->DeleteSession(&context, request, &response).ok());
  }
  TestServer third(options);
  EXPECT_EQ(third.server()->restored().sessions, 0);
  std::filesystem::remove_all(dir);
}

// A byte flipped in the middle of a stored journal: the restart neither cuts nor replays it; the
// session is quarantined (kept whole, listed, its id refused) until an admin removes it.
TEST(ServerE2eTest, ACorruptJournalQuarantinesItsSession) {
  char pattern[] = "/tmp/rsp_e2e_quarantine.XXXXXX";
  const std::string dir = mkdtemp(pattern);
  server::ServerOptions options;
  options.data_dir = dir;
  options.snapshot_records = 0;
  const auto messages = SimulatedMessages(10.0);
  {
    TestServer first(options);
    ASSERT_TRUE(first.Create("s").ok());
    // In four streams, each acknowledged (committed) before the next: four commits at least.
    const size_t quarter = messages.size() / 4 + 1;
    for (size_t from = 0; from < messages.size(); from += quarter) {
      SensorStreamer streamer(first.channel(), {"s", "robot"});
      for (size_t k = from; k < std::min(messages.size(), from + quarter); ++k) {
        ASSERT_TRUE(streamer.Send(messages[k]).ok());
      }
      ASSERT_TRUE(streamer.Finish().ok());
    }
    WaitApplied(&first, "s", messages.size());
  }
  const std::string segment = dir + "/sessions/s-s/journal-00000000000000000000.log";
  std::string before;
  {
    std::ifstream in(segment, std::ios::binary);
    before.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  ASSERT_GT(before.size(), 1000u);
  // A byte of the middle frame (a record, or a compressed journal's block of them) flipped.
  std::vector<size_t> frames;
  for (size_t at = 8; at + 8 <= before.size(); at += 8 + server::GetUint32(&before[at])) {
    frames.push_back(at);
  }
  ASSERT_GE(frames.size(), 3u);
  before[frames[frames.size() / 2] + 8] ^= 0x01;
  { std::ofstream(segment, std::ios::binary | std::ios::trunc) << before; }

  TestServer second(options);
  EXPECT_EQ(second.server()->restored().sessions, 0);
  ASSERT_EQ(second.server()->restored().problems.size(), 1u);
  EXPECT_NE(second.server()->restored().problems[0].find("quarantined"), std::string::npos)
      << second.server()->restored().problems[0];
  grpc::ClientContext context;
  pb::ListSessionsResponse list;
  ASSERT_TRUE(second.stub()->ListSessions(&context, {}, &list).ok());
  EXPECT_EQ(list.sessions_size(), 0);
  ASSERT_EQ(list.quarantined_size(), 1);
  EXPECT_EQ(list.quarantined(0).session_id(), "s");
  EXPECT_NE(list.quarantined(0).reason().find("damaged in the middle"), std::string::npos)
      << list.quarantined(0).reason();
  std::string kept;
  {
    std::ifstream in(list.quarantined(0).folder() + "/journal-00000000000000000000.log",
                     std::ios::binary);
    kept.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  EXPECT_EQ(kept, before);  // Byte for byte: nothing cut.
  const grpc::Status refused = second.Create("s");
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(refused.error_message().find("quarantine"), std::string::npos)
      << refused.error_message();
  std::filesystem::remove_all(list.quarantined(0).folder());
  std::filesystem::remove(list.quarantined(0).folder() + ".reason");
  EXPECT_TRUE(second.Create("s").ok());  // The admin freed the id.
  std::filesystem::remove_all(dir);
}

// A watcher that reconnects follows its session through a restart of the server (a data
// directory, the same port): it ends when the session is deleted, with the whole run seen.
TEST(ServerE2eTest, AReconnectingWatcherFollowsItsSessionThroughAServerRestart) {
  char pattern[] = "/tmp/rsp_e2e_watch_restart.XXXXXX";
  const std::string dir = mkdtemp(pattern);
  server::ServerOptions options;
  options.data_dir = dir;
  const auto messages = SimulatedMessages(20.0);
  const size_t half = messages.size() / 2;
  auto first = std::make_unique<TestServer>(options);
  const int port = first->server()->port();
  ASSERT_TRUE(first->Create("s").ok());
  MapWatcher watcher(clients::MakeChannel("127.0.0.1:" + std::to_string(port)), "s");
  watcher.ReconnectFor(Scaled(std::chrono::seconds(60)));
  std::atomic<uint64_t> seen{0};
  grpc::Status status;
  std::thread thread([&] {
    status =
        watcher.Run([&](const pb::Update&, const WatchedMap& map) { seen = map.applied_messages; });
  });
  StreamAll(first.get(), "s", {messages.begin(), messages.begin() + half});
  ASSERT_TRUE(WaitFor([&] { return seen >= half; }, std::chrono::seconds(10)));
  first.reset();  // Stopping: the watcher hears a final update, then nothing.

  TestServer second(options, port);
  ASSERT_EQ(second.server()->restored().sessions, 1);
  {
    SensorStreamer streamer(second.channel(), {"s", "robot"});
    for (size_t k = half; k < messages.size(); ++k) ASSERT_TRUE(streamer.Send(messages[k]).ok());
    ASSERT_TRUE(streamer.Finish().ok());
  }
  const pb::MapResponse map = WaitApplied(&second, "s", messages.size());
  EXPECT_TRUE(WaitFor([&] { return seen >= messages.size(); }, std::chrono::seconds(10)))
      << "the watcher saw " << seen << " of " << messages.size() << " messages applied";
  ASSERT_TRUE(second.Delete("s").ok());
  thread.join();
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_GE(watcher.reconnects(), 1);
  EXPECT_EQ(watcher.map().landmarks.size(), static_cast<size_t>(map.landmarks_size()));
  std::filesystem::remove_all(dir);
}

TEST(ServerE2eTest, SequenceZeroIsRejectedAndTheStreamGoesOn) {
  TestServer server;
  ASSERT_TRUE(server.Create("s").ok());
  const auto messages = SimulatedMessages(1.0);
  grpc::ClientContext context;
  auto stream = server.stub()->StreamSensors(&context);
  pb::SensorMessage open;
  open.mutable_open()->set_session_id("s");
  open.mutable_open()->set_stream_id("robot");
  ASSERT_TRUE(stream->Write(open));
  pb::SensorMessage zero = messages[0];
  zero.set_sequence(0);
  ASSERT_TRUE(stream->Write(zero));
  for (size_t k = 0; k < messages.size(); ++k) {
    pb::SensorMessage message = messages[k];
    message.set_sequence(k + 1);
    ASSERT_TRUE(stream->Write(message));
  }
  stream->WritesDone();
  pb::StreamAck ack;
  std::vector<pb::Rejection> rejections;
  uint64_t applied = 0;
  while (stream->Read(&ack)) {
    applied = ack.applied_sequence();
    for (const auto& rejection : ack.rejections()) rejections.push_back(rejection);
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(applied, messages.size());
  ASSERT_EQ(rejections.size(), 1u);
  EXPECT_EQ(rejections[0].sequence(), 0u);
  EXPECT_EQ(rejections[0].code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(rejections[0].message().find("sequence must be >= 1"), std::string::npos);
  EXPECT_EQ(server.Stats("s").rejected_messages(), 1u);
}

TEST(ServerE2eTest, BadMessagesMidStreamAreRejectedPreciselyAndChangeNothing) {
  TestServer server;
  ASSERT_TRUE(server.Create("clean").ok());
  ASSERT_TRUE(server.Create("dirty").ok());
  const auto messages = SimulatedMessages(30.0);
  StreamAll(&server, "clean", messages);

  grpc::ClientContext context;
  auto stream = server.stub()->StreamSensors(&context);
  pb::SensorMessage open;
  open.mutable_open()->set_session_id("dirty");
  open.mutable_open()->set_stream_id("robot");
  ASSERT_TRUE(stream->Write(open));
  uint64_t sequence = 0;
  std::vector<uint64_t> bad;
  auto send = [&](pb::SensorMessage message) {
    message.set_sequence(++sequence);
    ASSERT_TRUE(stream->Write(message));
  };
  for (size_t k = 0; k < messages.size(); ++k) {
    send(messages[k]);
    if (k % 700 != 350 || !messages[k].has_odometry()) continue;
    size_t last_scan = k;
    while (!messages[last_scan].has_scan()) --last_scan;
    pb::SensorMessage nan_scan = messages[last_scan];
    nan_scan.set_time(messages[k].time() + 0.001);
    nan_scan.mutable_scan()->set_ranges(5, std::numeric_limits<float>::quiet_NaN());
    pb::SensorMessage backwards = messages[k];
    backwards.set_time(messages[k].time() - 1.0);
    pb::SensorMessage empty;
    empty.set_time(messages[k].time());
    pb::SensorMessage control;  // This session's motion comes from odometry poses.
    control.set_time(messages[k].time() + 0.002);
    control.mutable_control()->set_u0(1.0);
    for (auto& message : {nan_scan, backwards, empty, control}) {
      send(message);
      bad.push_back(sequence);
    }
  }
  stream->WritesDone();
  pb::StreamAck ack;
  std::map<uint64_t, pb::Rejection> rejections;
  uint64_t applied = 0;
  while (stream->Read(&ack)) {
    applied = ack.applied_sequence();
    for (const auto& rejection : ack.rejections()) rejections[rejection.sequence()] = rejection;
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(applied, sequence);
  ASSERT_EQ(rejections.size(), bad.size());
  for (size_t k = 0; k < bad.size(); k += 4) {
    EXPECT_EQ(rejections[bad[k]].code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(rejections[bad[k]].message().find("NaN"), std::string::npos);
    EXPECT_EQ(rejections[bad[k + 1]].code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(rejections[bad[k + 1]].message().find("does not advance"), std::string::npos);
    EXPECT_EQ(rejections[bad[k + 2]].code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(rejections[bad[k + 2]].message().find("no payload"), std::string::npos);
    EXPECT_EQ(rejections[bad[k + 3]].code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(rejections[bad[k + 3]].message().find("odometry poses"), std::string::npos);
  }
  const pb::MapResponse clean = WaitApplied(&server, "clean", messages.size());
  const pb::MapResponse dirty = WaitApplied(&server, "dirty", messages.size());
  EXPECT_EQ(dirty.pose().SerializeAsString(), clean.pose().SerializeAsString());
  ASSERT_EQ(dirty.landmarks_size(), clean.landmarks_size());
  for (int k = 0; k < clean.landmarks_size(); ++k) {
    EXPECT_EQ(dirty.landmarks(k).SerializeAsString(), clean.landmarks(k).SerializeAsString());
  }
}

// Hardening: a server that cannot listen fails cleanly (it crashed in Shutdown), a second
// server on a taken port fails instead of sharing it (SO_REUSEPORT), and an oversized session
// id is refused without being echoed back.
TEST(ServerE2eTest, ListenFailuresAreErrorsAndAPortIsNotShared) {
  std::unique_ptr<server::RspServer> server;
  server::ServerOptions options;
  options.listen = "nonsense";
  options.insecure = true;  // Not loopback: plaintext there needs it.
  core::Status status = server::RspServer::Start(options, &server);
  EXPECT_EQ(status.code(), core::StatusCode::kUnavailable);
  EXPECT_NE(status.message().find("cannot listen on nonsense"), std::string::npos);
  EXPECT_EQ(server, nullptr);
  // A message limit past what a journal record holds is refused before anything starts.
  server::ServerOptions huge_messages;
  huge_messages.max_message_bytes = 100 << 20;
  status = server::RspServer::Start(huge_messages, &server);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("--max-message-bytes must be <="), std::string::npos);
  EXPECT_EQ(server, nullptr);

  TestServer first;
  options.listen = first.address();
  status = server::RspServer::Start(options, &server);
  EXPECT_EQ(status.code(), core::StatusCode::kUnavailable) << "a second server took the port";
  ASSERT_TRUE(first.Create("still-mine").ok());
  pb::Session session;
  EXPECT_TRUE(clients::SlamClient(first.channel()).GetSession("still-mine", &session).ok());
}

TEST(ServerE2eTest, AHugeSessionIdIsRefusedWithoutBeingEchoed) {
  TestServer server;
  const std::string huge(100000, 'x');
  // Through the stub, without the routing header (100 KB of metadata is refused by gRPC).
  pb::GetMapRequest request;
  request.set_session_id(huge);
  pb::MapResponse map;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::Status status = server.stub()->GetMap(&context, request, &map);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("100000 characters"), std::string::npos);
  EXPECT_LT(status.error_message().size(), 200u);
  status = server.Create(huge);  // Create sends no header: its id is in the request only.
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_LT(status.error_message().size(), 200u);
  // The channel is still usable.
  EXPECT_TRUE(server.Create("after-the-huge-one").ok());
}

TEST(ServerE2eTest, ClientErrorsGetPreciseStatuses) {
  server::ServerOptions options;
  options.max_sessions = 2;
  options.max_message_bytes = 64 << 10;
  TestServer server(options);
  grpc::Status status;
  server.Map("nobody", &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(status.error_message().find("nobody"), std::string::npos);

  core::PipelineOptions invalid = core::DefaultPipelineOptions(core::CaseStudyOne());
  invalid.laser.max_range_m = -1.0;
  status = server.Create("bad", nullptr, invalid);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("laser.max_range_m"), std::string::npos);
  EXPECT_EQ(server.Create("no spaces please").error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  ASSERT_TRUE(server.Create("one").ok());
  EXPECT_EQ(server.Create("one").error_code(), grpc::StatusCode::ALREADY_EXISTS);
  pb::Session chosen;
  ASSERT_TRUE(server.Create("", &chosen).ok());
  EXPECT_FALSE(chosen.session_id().empty());
  status = server.Create("three");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);

  // Watch and stream on an unknown session.
  {
    grpc::ClientContext context;
    pb::WatchRequest request;
    request.set_session_id("nobody");
    auto reader = server.stub()->Watch(&context, request);
    pb::Update update;
    EXPECT_FALSE(reader->Read(&update));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    SensorStreamer streamer(server.channel(), {"nobody", "robot"});
    EXPECT_EQ(streamer.Send(SimulatedMessages(0.05).front()).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  // An oversized scan (96 KB, over the 64 KiB limit here) is rejected with RESOURCE_EXHAUSTED
  // saying so; the stream goes on and the session is untouched.
  {
    grpc::ClientContext context;
    auto stream = server.stub()->StreamSensors(&context);
    pb::SensorMessage open;
    open.mutable_open()->set_session_id("one");
    ASSERT_TRUE(stream->Write(open));
    pb::SensorMessage huge = SimulatedMessages(0.05).front();
    huge.set_sequence(1);
    for (int k = 0; k < 24000; ++k) huge.mutable_scan()->add_ranges(1.0f);
    ASSERT_TRUE(stream->Write(huge));
    stream->WritesDone();
    pb::StreamAck ack;
    std::vector<pb::Rejection> rejections;
    while (stream->Read(&ack)) {
      for (const auto& rejection : ack.rejections()) rejections.push_back(rejection);
    }
    EXPECT_TRUE(stream->Finish().ok());
    ASSERT_EQ(rejections.size(), 1u);
    EXPECT_EQ(rejections[0].code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(rejections[0].message().find("limit"), std::string::npos);
    EXPECT_EQ(server.Map("one").applied_messages(), 0u);
  }
  EXPECT_EQ(server.Delete("nobody").error_code(), grpc::StatusCode::NOT_FOUND);
  {
    pb::TrajectoryResponse page;
    clients::SlamClient client(server.channel());
    EXPECT_EQ(client.GetTrajectoryPage("nobody", 0, 10, &page).error_code(),
              grpc::StatusCode::NOT_FOUND);
    status = client.GetTrajectoryPage("one", 0, -1, &page);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("max_poses"), std::string::npos);
  }
}

TEST(ServerE2eTest, RefusesCallsRoutedForAnotherSession) {
  TestServer server;
  ASSERT_TRUE(server.Create("mine").ok());
  auto routed_for = [](const std::string& header) {
    auto context = std::make_unique<grpc::ClientContext>();
    context->AddMetadata(proto::kSessionHeader, header);
    return context;
  };
  pb::GetMapRequest request;
  request.set_session_id("mine");
  pb::MapResponse map;
  grpc::Status status = server.stub()->GetMap(routed_for("other").get(), request, &map);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("x-rsp-session 'other' does not match session_id 'mine'"),
            std::string::npos)
      << status.error_message();
  EXPECT_TRUE(server.stub()->GetMap(routed_for("mine").get(), request, &map).ok());

  pb::DeleteSessionRequest remove;
  remove.set_session_id("mine");
  pb::DeleteSessionResponse removed;
  EXPECT_EQ(server.stub()->DeleteSession(routed_for("other").get(), remove, &removed).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  auto context = routed_for("other");
  auto stream = server.stub()->StreamSensors(context.get());
  pb::SensorMessage open;
  open.mutable_open()->set_session_id("mine");
  stream->Write(open);
  stream->WritesDone();
  pb::StreamAck ack;
  while (stream->Read(&ack)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(server.Map("mine").applied_messages(), 0u);  // The session is untouched.
}

TEST(ServerE2eTest, ClientProposesTheIdOfAnUnnamedSession) {
  TestServer server;
  clients::SlamClient client(server.channel());
  pb::Session first, second;
  const core::PipelineOptions options = core::DefaultPipelineOptions(core::CaseStudyOne());
  pb::SessionConfig config;
  proto::ToProto(options, &config);
  ASSERT_TRUE(client.CreateSession("", config, {}, &first).ok());
  ASSERT_TRUE(client.CreateSession("", config, {}, &second).ok());
  EXPECT_EQ(first.session_id().rfind("rsp-", 0), 0u) << first.session_id();
  EXPECT_EQ(first.session_id().size(), 20u);
  EXPECT_NE(first.session_id(), second.session_id());
  pb::Session found;
  EXPECT_TRUE(client.GetSession(first.session_id(), &found).ok());
}

// A byte buffer's contents.
std::string BufferBytes(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (!buffer.Dump(&slices).ok()) return bytes;
  for (const auto& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  return bytes;
}

// A bidi call driven as raw bytes: writes `requests` in order, reads every response.
class RawBidiCall : public grpc::ClientBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit RawBidiCall(std::vector<std::string> requests) : requests_(std::move(requests)) {}
  void Start() {
    StartRead(&response_);
    WriteNext();
    StartCall();
  }
  void OnWriteDone(bool ok) override {
    if (ok) WriteNext();
  }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    bytes_ += BufferBytes(response_);
    StartRead(&response_);
  }
  void OnDone(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mutex_);
    status_ = status;
    done_ = true;
    changed_.notify_all();
  }
  grpc::Status Wait(std::string* bytes = nullptr) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return done_; });
    if (bytes) *bytes = bytes_;
    return status_;
  }

 private:
  void WriteNext() {
    if (next_ == requests_.size()) {
      StartWritesDone();
      return;
    }
    grpc::Slice slice(requests_[next_++]);
    request_ = grpc::ByteBuffer(&slice, 1);
    StartWrite(&request_);
  }

  std::vector<std::string> requests_;
  size_t next_ = 0;
  grpc::ByteBuffer request_, response_;
  std::string bytes_;  // Every response, as received.
  std::mutex mutex_;
  std::condition_variable changed_;
  bool done_ = false;
  grpc::Status status_;
};

// A unary call with raw bytes as its request.
grpc::Status RawUnaryCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                          const std::string& bytes, std::string* reply = nullptr) {
  grpc::GenericStub generic(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::Slice slice(bytes);
  grpc::ByteBuffer request(&slice, 1), response;
  std::mutex mutex;
  std::condition_variable done;
  bool finished = false;
  grpc::Status status;
  generic.UnaryCall(&context, method, grpc::StubOptions(), &request, &response,
                    [&](grpc::Status s) {
                      std::lock_guard<std::mutex> lock(mutex);
                      status = s;
                      finished = true;
                      done.notify_all();
                    });
  std::unique_lock<std::mutex> lock(mutex);
  done.wait(lock, [&] { return finished; });
  if (reply && status.ok()) *reply = BufferBytes(response);
  return status;
}

TEST(ServerE2eTest, AnswersTheStandardHealthCheck) {
  TestServer server;
  std::string bytes;
  // HealthCheckRequest{service: ""} is empty on the wire.
  const grpc::Status status =
      RawUnaryCall(server.channel(), "/grpc.health.v1.Health/Check", "", &bytes);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(bytes, std::string("\x08\x01", 2));  // HealthCheckResponse{status: SERVING}.
}

TEST(ServerE2eTest, ServerReflectionListsTheSlamAndHealthServices) {
  TestServer server;
  grpc::GenericStub generic(server.channel());
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  // Server reflection (grpc.reflection.v1alpha) as raw bytes, since Debian ships no
  // reflection.proto: ServerReflectionRequest{list_services: ""} is field 7, an empty string.
  RawBidiCall reader({std::string("\x3a\x00", 2)});
  generic.PrepareBidiStreamingCall(&context,
                                   "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
                                   grpc::StubOptions(), &reader);
  reader.Start();
  std::string bytes;
  const grpc::Status status = reader.Wait(&bytes);
  ASSERT_TRUE(status.ok()) << status.error_message();
  // ListServiceResponse (field 6) of ServiceResponse{name} entries.
  EXPECT_NE(bytes.find("rsp.v1.SlamService"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.health.v1.Health"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.reflection.v1alpha.ServerReflection"), std::string::npos);
}

TEST(ServerE2eTest, UndecodableBytesGetInvalidArgumentNamingTheMessage) {
  TestServer server;
  ASSERT_TRUE(server.Create("raw").ok());
  const std::string garbage("\xff\xff\xff\xff\x0f", 5);  // A varint key that never ends.
  for (const char* method : {"GetSession", "GetMap", "CreateSession", "DeleteSession",
                             "ListSessions", "GetPose", "GetStats", "GetTrajectory"}) {
    const grpc::Status status =
        RawUnaryCall(server.channel(), std::string("/rsp.v1.SlamService/") + method, garbage);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << method;
    EXPECT_NE(status.error_message().find("not a valid rsp.v1."), std::string::npos)
        << method << ": " << status.error_message();
  }
  {  // Server-streaming: Watch.
    grpc::GenericStub generic(server.channel());
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    RawBidiCall call({garbage});
    generic.PrepareBidiStreamingCall(&context, "/rsp.v1.SlamService/Watch", grpc::StubOptions(),
                                     &call);
    call.Start();
    const grpc::Status status = call.Wait();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_NE(status.error_message().find("rsp.v1.WatchRequest"), std::string::npos)
        << status.error_message();
  }
  // A stream: a good open, a good message, then bytes that are no SensorMessage.
  pb::SensorMessage open;
  open.mutable_open()->set_session_id("raw");
  open.mutable_open()->set_stream_id("robot");
  pb::SensorMessage good = SimulatedMessages(0.1).front();
  good.set_sequence(1);
  grpc::GenericStub generic(server.channel());
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  RawBidiCall call({open.SerializeAsString(), good.SerializeAsString(), garbage});
  generic.PrepareBidiStreamingCall(&context, "/rsp.v1.SlamService/StreamSensors",
                                   grpc::StubOptions(), &call);
  call.Start();
  const grpc::Status status = call.Wait();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("message 3 of the stream"), std::string::npos)
      << status.error_message();
  // What came before the bad bytes was applied; the session is whole and takes more.
  EXPECT_EQ(WaitApplied(&server, "raw", 1).applied_messages(), 1u);
  pb::Session found;
  grpc::ClientContext get;
  pb::GetSessionRequest request;
  request.set_session_id("raw");
  EXPECT_TRUE(server.stub()->GetSession(&get, request, &found).ok());
}

TEST(ServerE2eTest, SizesAreBoundedTheMemoryBudgetHoldsAndTheMapCapIsCounted) {
  server::ServerOptions options;
  core::PipelineOptions pipeline = core::DefaultPipelineOptions(core::CaseStudyOne());
  pipeline.maintenance.max_landmarks = 4;  // Case Study One has 10 posts.
  pipeline.maintenance.promote_after_sightings = 2;
  // Room for two sessions such as this one, not three.
  server::SessionLimits limits;
  options.max_memory_bytes = 2 * server::Session::EstimateMemoryBytes(pipeline, limits) + 1000;
  TestServer server(options);

  core::PipelineOptions huge = pipeline;
  huge.algorithm = core::Algorithm::kFastSlam2;
  huge.particles.pose_particles = 20000000;
  const auto start = std::chrono::steady_clock::now();
  grpc::Status status = server.Create("huge", nullptr, huge);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("particles.pose_particles must be in [1, 100000]"),
            std::string::npos)
      << status.error_message();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(2));

  ASSERT_TRUE(server.Create("capped", nullptr, pipeline).ok());
  ASSERT_TRUE(server.Create("second", nullptr, pipeline).ok());
  status = server.Create("third", nullptr, pipeline);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(status.error_message().find("memory budget"), std::string::npos)
      << status.error_message();
  ASSERT_TRUE(server.Delete("second").ok());
  EXPECT_TRUE(server.Create("third", nullptr, pipeline).ok()) << "the budget was given back";

  const auto messages = SimulatedMessages(60.0);
  StreamAll(&server, "capped", messages);
  const pb::MapResponse map = WaitApplied(&server, "capped", messages.size());
  int confirmed = 0;
  for (const auto& landmark : map.landmarks())
    confirmed += landmark.status() == pb::LANDMARK_CONFIRMED;
  EXPECT_EQ(confirmed, 4);
  EXPECT_GT(server.Stats("capped").landmarks_refused_at_cap(), 0u);
}

// A map larger than the message limit: 200 landmarks (about 16 KB) under a 4 KB limit.
TEST(ServerE2eTest, AMapLargerThanTheMessageLimitIsPagedAndItsSnapshotSplit) {
  server::ServerOptions options;
  options.max_message_bytes = 4096;
  TestServer server(options);
  core::PipelineOptions pipeline = core::DefaultPipelineOptions(core::CaseStudyOne());
  pipeline.association.mode = core::AssociationMode::kKnownId;
  pipeline.maintenance.promote_after_sightings = 1;
  ASSERT_TRUE(server.Create("big", nullptr, pipeline).ok());
  constexpr int kLandmarks = 200;
  std::vector<pb::SensorMessage> messages;
  messages.push_back(proto::ToProto(0, core::OdometryPose{0.0, {0, 0, 0}}));
  for (int set = 0; set < kLandmarks / 20; ++set) {  // 20 per message: each under the limit.
    const double t = 0.01 * (set + 1);
    messages.push_back(proto::ToProto(0, core::OdometryPose{t, {0, 0, 0}}));
    core::ObservationSet observations{t, {}};
    for (int k = 0; k < 20; ++k) {
      const int id = 20 * set + k;
      core::RangeBearing z;
      z.range = 0.2 + 0.004 * id;
      z.bearing = -1.4 + 0.014 * id;
      z.covariance = Eigen::Matrix2d::Identity() * 1e-6;
      z.known_id = id + 1;
      observations.observations.push_back(z);
    }
    messages.push_back(proto::ToProto(0, observations));
  }
  StreamAll(&server, "big", messages);
  ASSERT_EQ(server.Stats("big").rejected_messages(), 0u);

  // One page as an independent client gets it: under the limit, saying how much there is.
  pb::GetMapRequest request;
  request.set_session_id("big");
  pb::MapResponse page;
  grpc::ClientContext context;
  const grpc::Status status = server.stub()->GetMap(&context, request, &page);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(page.total_landmarks(), static_cast<uint32_t>(kLandmarks));
  EXPECT_GT(page.landmarks_size(), 0);
  EXPECT_LT(page.landmarks_size(), kLandmarks);
  EXPECT_LE(page.ByteSizeLong(), 4096u);

  // The client library reads every page: the whole map, each landmark once.
  const pb::MapResponse map = server.Map("big");
  ASSERT_EQ(map.landmarks_size(), kLandmarks);
  std::set<int64_t> ids;
  for (const auto& landmark : map.landmarks()) ids.insert(landmark.known_id());
  EXPECT_EQ(ids.size(), static_cast<size_t>(kLandmarks));

  // A new watcher's snapshot arrives in parts; its callback sees only the whole map.
  MapWatcher watcher(server.channel(), "big");
  int parts = 0;
  size_t seen_landmarks = 0;
  std::thread thread([&] {
    watcher.Run([&](const pb::Update& update, const WatchedMap& watched) {
      EXPECT_FALSE(update.more_follows());
      seen_landmarks = watched.landmarks.size();
      watcher.Cancel();
    });
  });
  thread.join();
  parts = static_cast<int>(watcher.map().updates);
  EXPECT_EQ(seen_landmarks, static_cast<size_t>(kLandmarks));
  EXPECT_GT(parts, 1) << "the snapshot went as one message over the limit";
}

TEST(ServerE2eTest, ShutdownFinishesInFlightWorkAndEndsWatchersWithAFinalUpdate) {
  auto server = std::make_unique<TestServer>();
  ASSERT_TRUE(server->Create("draining").ok());
  MapWatcher watcher(server->channel(), "draining");
  grpc::Status watch_status;
  std::thread thread([&] { watch_status = watcher.Run(); });
  const auto messages = SimulatedMessages(20.0);
  StreamAll(server.get(), "draining", messages);
  server->server()->Shutdown();
  thread.join();
  EXPECT_TRUE(watch_status.ok()) << watch_status.error_message();
  EXPECT_TRUE(watcher.map().final);
  EXPECT_EQ(watcher.map().applied_messages, messages.size());
}

// Intensities end to end: a session with both extractors maps three retro-reflective beacons
// from scans that carry intensities, and refuses a scan without them.
TEST(ServerE2eTest, ReflectorBeaconsAreMappedFromScanIntensities) {
  TestServer server;
  core::PipelineOptions options = core::DefaultPipelineOptions(core::CaseStudyOne());
  options.extractors = {core::CylinderExtractorOptions{}, core::ReflectorExtractorOptions{}};
  ASSERT_TRUE(server.Create("beacons", nullptr, options).ok());
  const core::LaserOptions& laser = options.laser;
  const std::vector<std::pair<double, double>> beacons = {{0.5, -0.8}, {0.7, 0.0}, {0.6, 0.8}};
  core::LaserScan scan;
  scan.angle_min = -0.5 * laser.field_of_view_rad;
  scan.angle_increment = laser.angular_resolution_rad;
  scan.ranges.assign(laser.beam_count, std::numeric_limits<double>::infinity());
  scan.intensities.assign(laser.beam_count, 0.0);
  for (const auto& [range, bearing] : beacons) {
    const int centre =
        static_cast<int>(std::lround((bearing - scan.angle_min) / scan.angle_increment));
    for (int k = centre - 1; k <= centre + 1; ++k) {
      scan.ranges[k] = range;
      scan.intensities[k] = 1.0;
    }
  }
  const core::Pose2 start = core::CaseStudyOne().initial_pose;
  std::vector<pb::SensorMessage> messages;
  for (int step = 0; step <= 100; ++step) {  // One second at rest: 100 odometry, 10 scans.
    const double time = 0.01 * step;
    if (step % 10 == 5) {
      scan.time = time;
      messages.push_back(proto::ToProto(0, scan));
    }
    messages.push_back(proto::ToProto(0, core::OdometryPose{time, start}));
  }
  core::LaserScan dark = scan;
  dark.time = 1.005;
  dark.intensities.clear();
  messages.push_back(proto::ToProto(0, dark));
  SensorStreamer streamer(server.channel(), {"beacons", "robot"});
  for (const auto& message : messages) ASSERT_TRUE(streamer.Send(message).ok());
  ASSERT_TRUE(streamer.Finish().ok());
  const auto rejections = streamer.rejections();
  ASSERT_EQ(rejections.size(), 1u);
  EXPECT_EQ(rejections[0].code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(rejections[0].message().find("no intensities"), std::string::npos);
  const pb::MapResponse map = WaitApplied(&server, "beacons", messages.size() - 1);
  std::vector<Eigen::Vector2d> mapped;
  for (const auto& landmark : map.landmarks()) {
    if (landmark.status() == pb::LANDMARK_CONFIRMED)
      mapped.emplace_back(landmark.x(), landmark.y());
  }
  ASSERT_EQ(mapped.size(), beacons.size());
  const core::Pose2 sensor = start.Compose(laser.robot_T_sensor);
  for (const auto& [range, bearing] : beacons) {
    const Eigen::Vector2d expected =
        sensor.TransformPoint({range * std::cos(bearing), range * std::sin(bearing)});
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& position : mapped) nearest = std::min(nearest, (position - expected).norm());
    EXPECT_LT(nearest, 0.01) << "beacon at " << range << " m, " << bearing << " rad";
  }
}

TEST(ConfigFileTest, ShippedConfigsParseAndValidate) {
  for (const char* name : {"pioneer_hokuyo.textproto", "victoria_park.textproto",
                           "mrclam.textproto", "pioneer_hokuyo.json"}) {
    pb::SessionConfig config;
    const std::string path = std::string(RSP_SOURCE_DIR) + "/configs/" + name;
    core::Status status = proto::LoadConfigFile(path, &config);
    ASSERT_TRUE(status.ok()) << status.message();
    core::PipelineOptions options;
    status = proto::FromProto(config, &options);
    EXPECT_TRUE(status.ok()) << name << ": " << status.message();
  }
  pb::SessionConfig config;
  ASSERT_TRUE(proto::LoadConfigFile(
                  std::string(RSP_SOURCE_DIR) + "/configs/victoria_park.textproto", &config)
                  .ok());
  core::PipelineOptions options;
  ASSERT_TRUE(proto::FromProto(config, &options).ok());
  EXPECT_EQ(options.motion.type, core::MotionModelType::kAckermann);
  EXPECT_DOUBLE_EQ(options.laser.robot_T_sensor.x, 3.78);
  EXPECT_EQ(options.laser.beam_count, 361);
  EXPECT_EQ(options.association.mode, core::AssociationMode::kJointCompatibility);
}

TEST(ConfigFileTest, UnknownFieldsAndBadValuesAreRejectedWithTheirPlace) {
  pb::SessionConfig config;
  core::Status status = proto::ParseConfigText("laser {\n  max_range: 3\n}\n", &config);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("line 2"), std::string::npos) << status.message();
  EXPECT_NE(status.message().find("max_range"), std::string::npos);
  status = proto::ParseConfigJson(R"({"laser": {"maxRange": 3}})", &config);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  ASSERT_TRUE(proto::ParseConfigText(
                  "extractors { cylinders { min_diameter_m: 0.5 max_diameter_m: 0.1 } }", &config)
                  .ok());
  core::PipelineOptions options;
  status = proto::FromProto(config, &options);
  EXPECT_NE(status.message().find("cylinders.min_diameter_m"), std::string::npos);
  // Round trip: core options -> proto -> core options are the same.
  const core::PipelineOptions original = core::DefaultPipelineOptions(core::FourByFourLoop());
  proto::ToProto(original, &config);
  ASSERT_TRUE(proto::FromProto(config, &options).ok());
  EXPECT_EQ(options.laser.max_range_m, original.laser.max_range_m);
  EXPECT_EQ(options.association.search_radius_m, original.association.search_radius_m);
  core::PipelineOptions particles = original;
  particles.algorithm = core::Algorithm::kFastSlam2;
  particles.particles = {250, 12, 0.3, 99, {core::NoiseDistributionType::kStudentT, 5.0}};
  proto::ToProto(particles, &config);
  ASSERT_TRUE(proto::FromProto(config, &options).ok());
  EXPECT_EQ(options.algorithm, core::Algorithm::kFastSlam2);
  EXPECT_EQ(options.particles.pose_particles, 250);
  EXPECT_EQ(options.particles.landmark_particles, 12);
  EXPECT_EQ(options.particles.resample_ess_fraction, 0.3);
  EXPECT_EQ(options.particles.seed, 99u);
  EXPECT_EQ(options.particles.noise.type, core::NoiseDistributionType::kStudentT);
  EXPECT_EQ(options.particles.noise.student_t_dof, 5.0);
  ASSERT_TRUE(
      proto::ParseConfigText("algorithm: ALGORITHM_MPF particles { pose_particles: 0 }", &config)
          .ok());
  status = proto::FromProto(config, &options);
  EXPECT_NE(status.message().find("pose_particles"), std::string::npos) << status.message();
  ASSERT_TRUE(proto::ParseConfigText("association { mode: ASSOCIATION_JOINT_COMPATIBILITY "
                                     "joint_max_nodes: 0 }",
                                     &config)
                  .ok());
  status = proto::FromProto(config, &options);
  EXPECT_NE(status.message().find("association.joint_max_nodes"), std::string::npos)
      << status.message();
  core::PipelineOptions joint = original;
  joint.association.mode = core::AssociationMode::kJointCompatibility;
  joint.association.joint_max_nodes = 777;
  proto::ToProto(joint, &config);
  ASSERT_TRUE(proto::FromProto(config, &options).ok());
  EXPECT_EQ(options.association.mode, core::AssociationMode::kJointCompatibility);
  EXPECT_EQ(options.association.joint_max_nodes, 777);
}

}  // namespace
}  // namespace rsp::testing
