// Real datasets (../shared/datasets) through a real rsp-server on loopback: short slices, so
// that CI stays fast, with bounds a regression would cross. The figures each bound was set from
// are in the comments (measured with rsp-eval on the same slice).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "clients/datasets/dataset_scoring.h"
#include "clients/datasets/mrclam.h"
#include "clients/datasets/victoria_park.h"
#include "clients/eval/dataset_command.h"
#include "clients/eval/dataset_experiment.h"
#include "clients/eval/extraction_score.h"
#include "clients/lib/link_emulator.h"
#include "core/filter/compressed_ekf.h"
#include "core/pipeline/slam_pipeline.h"
#include "proto/config_file.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/rsp_server.h"

namespace rsp::testing {
namespace {

const std::string kVictoriaPark = std::string(RSP_SHARED_DIR) + "/datasets/victoria_park";
const std::string kMrclam = std::string(RSP_SHARED_DIR) + "/datasets/utias_mrclam/MRCLAM_Dataset1";

// rsp-eval without --server starts rsp-server as a process, found on PATH here (the test is no
// program beside it): the build's rsp-server goes first on PATH for the whole suite.
class ServerOnPath : public ::testing::Environment {
 public:
  void SetUp() override {
    const std::string folder = std::filesystem::path(RSP_SERVER_BINARY).parent_path().string();
    const char* path = std::getenv("PATH");
    setenv("PATH", (folder + ":" + (path ? path : "")).c_str(), 1);
  }
};
const auto* const kServerOnPath = ::testing::AddGlobalTestEnvironment(new ServerOnPath);

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.listen = "127.0.0.1:0";
    ASSERT_TRUE(server::RspServer::Start(options, &server_).ok());
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(server_->port()); }

  clients::DatasetRunOptions RunOptions(const std::string& config_name) {
    clients::DatasetRunOptions options;
    options.server = address();
    EXPECT_TRUE(proto::ParseConfigText(clients::EmbeddedConfig(config_name), &options.config).ok());
    return options;
  }

  // MRCLAM robot 1's first `seconds`, once straight to the server (`clean`) and once through a
  // link emulator on `link_spec` (`poor`, with the emulator's cut count).
  void Over(double seconds, const std::string& link_spec, clients::DatasetRun* clean,
            clients::DatasetRun* poor, int* cuts) {
    clients::MrclamOptions reader;
    reader.robot = 1;
    reader.max_time_s = seconds;
    clients::Dataset dataset;
    ASSERT_TRUE(clients::ReadMrclam(kMrclam, reader, &dataset).ok());
    ASSERT_TRUE(clients::RunDatasetThroughServer(dataset, RunOptions("mrclam"), clean).ok());
    clients::LinkOptions link_options;
    ASSERT_TRUE(clients::ParseLinkSpec(link_spec, &link_options).ok());
    std::unique_ptr<clients::LinkEmulator> link;
    ASSERT_TRUE(
        clients::LinkEmulator::Start(link_options, "127.0.0.1", server_->port(), &link).ok());
    auto options = RunOptions("mrclam");
    options.server = "127.0.0.1:" + std::to_string(link->port());
    const core::Status status = clients::RunDatasetThroughServer(dataset, options, poor);
    ASSERT_TRUE(status.ok()) << status.message();
    *cuts = link->stats().cuts;
  }

  static void ExpectSamePoses(const clients::DatasetRun& actual,
                              const clients::DatasetRun& expected) {
    ASSERT_EQ(actual.trajectory.size(), expected.trajectory.size());
    for (size_t i = 0; i < expected.trajectory.size(); ++i) {
      ASSERT_EQ(actual.trajectory[i].first, expected.trajectory[i].first) << i;
      ASSERT_EQ(actual.trajectory[i].second.x, expected.trajectory[i].second.x) << i;
      ASSERT_EQ(actual.trajectory[i].second.theta, expected.trajectory[i].second.theta) << i;
    }
  }

  std::unique_ptr<server::RspServer> server_;
};

TEST_F(DatasetTest, VictoriaParkDetectionsBeatDeadReckoningAgainstGps) {
  clients::VictoriaParkOptions reader;
  reader.max_scans = 1000;  // 227 s, 1140 GPS fixes.
  clients::Dataset dataset;
  ASSERT_TRUE(clients::ReadVictoriaPark(kVictoriaPark, reader, &dataset).ok());
  size_t observation_sets = 0;
  for (const auto& message : dataset.messages) observation_sets += message.has_observations();
  EXPECT_EQ(observation_sets, 1000u);
  // The fitted initial heading, from the data (36-38.5 deg in published and our own fits).
  EXPECT_NEAR(core::RadToDeg(dataset.initial_pose.theta), 37.8, 1.0);

  clients::DatasetRun run;
  const core::Status status =
      clients::RunDatasetThroughServer(dataset, RunOptions("victoria_park"), &run);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(run.rejected, 0u);
  EXPECT_EQ(run.stats.observations(), 8455u) << "every ACFR detection of the 1000 scans";
  const auto glitch = clients::FlagGpsGlitches(dataset.gps);
  const auto score = clients::ScoreAgainstGps(run.trajectory, dataset.robot_T_reference,
                                              dataset.gps, glitch, clients::kMaxEstimateGapS);
  // Measured: 1.73 m with 113 landmarks (joint compatibility, the tuned noise of 2026-12-15;
  // 1.92 m before it); dead reckoning 31 m.
  EXPECT_GT(score.fixes_scored, 600);  // 671: GPS has gaps.
  EXPECT_LT(score.rmse_without_glitches_m, 2.5);
  core::MotionModelOptions motion;
  motion.type = core::MotionModelType::kAckermann;
  const auto dead_reckoning = clients::ScoreAgainstGps(
      clients::DeadReckon(dataset.messages, dataset.initial_pose, *core::MakeMotionModel(motion)),
      dataset.robot_T_reference, dataset.gps, glitch, clients::kMaxEstimateGapS);
  EXPECT_GT(dead_reckoning.rmse_without_glitches_m, 10.0 * score.rmse_without_glitches_m);
  int confirmed = 0;
  for (const auto& landmark : run.landmarks)
    confirmed += landmark.status == core::LandmarkStatus::kConfirmed;
  EXPECT_GT(confirmed, 90);
  EXPECT_LT(confirmed, 140);
}

TEST_F(DatasetTest, VictoriaParkRawScansAreExtractedByTheServer) {
  clients::VictoriaParkOptions reader;
  reader.raw_scans = true;
  reader.max_scans = 500;
  clients::Dataset dataset;
  ASSERT_TRUE(clients::ReadVictoriaPark(kVictoriaPark, reader, &dataset).ok());
  ASSERT_EQ(dataset.reference_detections.size(), 500u);
  clients::DatasetRun run;
  const core::Status status =
      clients::RunDatasetThroughServer(dataset, RunOptions("victoria_park"), &run);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(run.stats.scans(), 500u);
  const auto glitch = clients::FlagGpsGlitches(dataset.gps);
  const auto score = clients::ScoreAgainstGps(run.trajectory, dataset.robot_T_reference,
                                              dataset.gps, glitch, clients::kMaxEstimateGapS);
  EXPECT_LT(score.rmse_without_glitches_m, 2.25);  // Measured: 1.807 m, 93 landmarks.

  // Our extraction against the ACFR detector's, within 0.5 m.
  core::PipelineOptions options;
  ASSERT_TRUE(proto::FromProto(RunOptions("victoria_park").config, &options).ok());
  std::vector<core::ObservationSet> ours;
  clients::ExtractionScore extraction;
  ASSERT_TRUE(clients::ScoreOwnExtraction(dataset, options, &ours, &extraction).ok());
  ASSERT_EQ(ours.size(), 500u);
  // Measured: recall 0.922, precision 0.878 (0.690 before fences were bridged, trunks with a
  // bush just behind dropped and silhouettes deeper than their radius dropped).
  EXPECT_GT(extraction.recall, 0.9);
  EXPECT_GT(extraction.precision, 0.85);
}

// The compressed EKF on Victoria Park's first 2,000 scans (the shipped config, its association
// and map maintenance, in process): the same estimate as the full EKF at the end, every
// landmark's mean and covariance to 1e-9 of the largest entry.
TEST(CompressedEkfDatasetTest, VictoriaParksFirst2000ScansGiveTheFullEkfsEstimate) {
  clients::VictoriaParkOptions reader;
  reader.max_scans = 2000;
  clients::Dataset dataset;
  ASSERT_TRUE(clients::ReadVictoriaPark(kVictoriaPark, reader, &dataset).ok());
  rsp::v1::SessionConfig config;
  ASSERT_TRUE(proto::ParseConfigText(clients::EmbeddedConfig("victoria_park"), &config).ok());
  core::PipelineOptions full;
  ASSERT_TRUE(proto::FromProto(config, &full).ok());
  full.algorithm = core::Algorithm::kEkf;
  core::PipelineOptions compressed = full;
  compressed.ekf.compressed.enabled = true;
  // Areas much smaller than the default (three times the laser's range): many global updates.
  compressed.ekf.compressed.area_radius_m = full.laser.max_range_m + 10.0;
  std::unique_ptr<core::SlamPipeline> a, b;
  const core::PoseEstimate start{dataset.initial_pose, Eigen::Matrix3d::Zero()};
  ASSERT_TRUE(core::SlamPipeline::Create(full, start, &a).ok());
  ASSERT_TRUE(core::SlamPipeline::Create(compressed, start, &b).ok());
  const Eigen::Matrix2d noise = full.observation_noise.Covariance(full.laser);
  for (const auto& message : dataset.messages) {
    for (core::SlamPipeline* pipeline : {a.get(), b.get()}) {
      if (message.has_control()) {
        ASSERT_TRUE(
            pipeline->AddControl({message.time(), {message.control().u0(), message.control().u1()}})
                .ok());
      } else if (message.has_observations()) {
        core::ObservationSet set;
        ASSERT_TRUE(proto::FromProto(message.observations(), message.time(), noise, &set).ok());
        ASSERT_TRUE(pipeline->AddObservations(set).ok());
      }
    }
  }
  a->Finish();
  b->Finish();
  const auto& filter = dynamic_cast<const core::CompressedEkf&>(b->filter());
  const core::SlamEstimate x = a->Estimate(), y = b->Estimate();
  const auto relative = [](const Eigen::MatrixXd& u, const Eigen::MatrixXd& v) {
    return (u - v).cwiseAbs().maxCoeff() / v.cwiseAbs().maxCoeff();
  };
  EXPECT_LT(relative(y.pose.pose.vector(), x.pose.pose.vector()), 1e-9);
  EXPECT_LT(relative(y.pose.covariance, x.pose.covariance), 1e-9);
  ASSERT_EQ(y.landmarks.size(), x.landmarks.size());
  ASSERT_GT(x.landmarks.size(), 100u);
  EXPECT_GT(filter.global_updates(), 50);
  for (size_t k = 0; k < x.landmarks.size(); ++k) {
    EXPECT_EQ(y.landmarks[k].id, x.landmarks[k].id);
    EXPECT_LT((y.landmarks[k].position - x.landmarks[k].position).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(relative(y.landmarks[k].covariance, x.landmarks[k].covariance), 1e-9);
  }
  const auto& whole = filter.whole();
  const auto& ekf = dynamic_cast<const core::EkfSlam&>(a->filter());
  const double state = relative(whole.state(), ekf.state());
  const double covariance = relative(whole.covariance(), ekf.covariance());
  EXPECT_LT(state, 1e-9);
  EXPECT_LT(covariance, 1e-9);
  std::printf(
      "%zu landmarks, %lld global updates, relative difference: state %.2e, covariance "
      "%.2e\n",
      x.landmarks.size(), static_cast<long long>(filter.global_updates()), state, covariance);
}

// Median |range error| against Vicon of one robot's sightings, as the reader turns them into
// observations (barcodes 18 and 61 left out: their ground truth is swapped in this copy).
// The median absolute deviation of the signed range errors against Vicon: their spread about a
// constant offset (the offset itself is the session's to estimate, calibration.range_bias).
double RangeErrorSpreadAgainstVicon(const clients::MrclamOptions& reader) {
  clients::Dataset dataset;
  EXPECT_TRUE(clients::ReadMrclam(kMrclam, reader, &dataset).ok());
  std::vector<double> errors;
  clients::ForEachSightingAtTruePose(
      dataset, [&](const core::Pose2& pose, const rsp::v1::RangeBearing& z) {
        if (z.known_id() == 18 || z.known_id() == 61) return;
        const Eigen::Vector2d landmark = dataset.landmark_truth.at(z.known_id());
        errors.push_back(z.range() - (landmark - pose.translation()).norm());
      });
  EXPECT_GT(errors.size(), 1000u);
  const auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const double offset = median(errors);
  for (double& e : errors) e = std::abs(e - offset);
  return median(errors);
}

TEST_F(DatasetTest, MrclamCommandDelayAppliesEachCommandThatMuchLater) {
  clients::MrclamOptions reader;
  reader.max_time_s = 60.0;
  clients::Dataset prompt, delayed;
  ASSERT_TRUE(clients::ReadMrclam(kMrclam, reader, &prompt).ok());
  reader.command_delay_s = 0.2;  // Ten rows of the 0.02 s grid.
  ASSERT_TRUE(clients::ReadMrclam(kMrclam, reader, &delayed).ok());
  std::vector<const rsp::v1::SensorMessage*> a, b;
  for (const auto& m : prompt.messages)
    if (m.has_control()) a.push_back(&m);
  for (const auto& m : delayed.messages)
    if (m.has_control()) b.push_back(&m);
  ASSERT_EQ(a.size(), b.size());
  int moving = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i]->time(), b[i]->time()) << "the time stamps stay";
    if (i < 10) {
      EXPECT_EQ(b[i]->control().u0(), 0.0);
      EXPECT_EQ(b[i]->control().u1(), 0.0);
      continue;
    }
    EXPECT_EQ(b[i]->control().u0(), a[i - 10]->control().u0()) << i;
    EXPECT_EQ(b[i]->control().u1(), a[i - 10]->control().u1()) << i;
    if (a[i - 10]->control().u0() != 0.0) ++moving;
  }
  EXPECT_GT(moving, 100);
  EXPECT_EQ(prompt.messages.size(), delayed.messages.size()) << "sightings unchanged";
}

TEST_F(DatasetTest, MrclamRangesAsDepthAlongTheCameraAxisAgreeWithVicon) {
  for (int robot : {1, 3, 5}) {
    clients::MrclamOptions reader;
    reader.robot = robot;
    reader.max_time_s = 600.0;
    const double modelled = RangeErrorSpreadAgainstVicon(reader);
    reader.range_is_depth = false;
    const double recorded = RangeErrorSpreadAgainstVicon(reader);
    std::printf("robot %d range error spread: modelled %.3f recorded %.3f\n", robot, modelled,
                recorded);
    EXPECT_LT(modelled, 0.035) << "robot " << robot;
    EXPECT_LT(modelled, 0.7 * recorded) << "robot " << robot;
  }
}

TEST_F(DatasetTest, MrclamKnownAssociationMapsEveryLandmarkAndFindsTheSwappedPair) {
  clients::MrclamOptions reader;
  reader.robot = 2;
  reader.max_time_s = 300.0;
  clients::Dataset dataset;
  ASSERT_TRUE(clients::ReadMrclam(kMrclam, reader, &dataset).ok());
  EXPECT_EQ(dataset.landmark_truth.size(), 15u);
  EXPECT_GT(dataset.dropped.at("sightings_of_robots_or_unknown_barcodes"), 0)
      << "sightings of other robots are not landmarks";
  clients::DatasetRun run;
  const core::Status status = clients::RunDatasetThroughServer(dataset, RunOptions("mrclam"), &run);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(run.rejected, 0u);
  const auto truth =
      clients::ScoreAgainstTruth(run.trajectory, dataset.truth, clients::kMaxEstimateGapS);
  EXPECT_EQ(truth.samples, 15001);
  // Measured: 0.46 m (0.26 m before online calibration, with a 0.09 m range offset fitted
  // to Vicon; the whole run: 0.35 against 0.24 m); dead reckoning 1.30 m.
  EXPECT_LT(truth.ate_rmse_m, 0.6);
  // The commands overstate the turn; the session says how much, and that it is consistent.
  ASSERT_TRUE(run.stats.has_calibration());
  EXPECT_LT(run.stats.calibration().turn_scale(), 0.95);
  EXPECT_GT(run.stats.calibration().turn_scale(), 0.7);
  EXPECT_LT(run.stats.calibration().turn_scale_sigma(), 0.05);
  EXPECT_NE(run.stats.consistency().state(), rsp::v1::HEALTH_DIVERGED)
      << run.stats.consistency().reason();
  const auto swaps = clients::FindSwappedIdentities(clients::SightedLandmarkPositions(dataset),
                                                    dataset.landmark_truth);
  const auto landmarks = clients::ScoreLandmarks(run.landmarks, dataset.landmark_truth, swaps);
  EXPECT_EQ(landmarks.doubled, 0);
  EXPECT_LT(landmarks.rmse_fitted_m, 0.3);  // Measured: 0.19 m (the same as recorded).
  ASSERT_EQ(landmarks.swapped_identities.size(), 1u);
  EXPECT_EQ(landmarks.swapped_identities[0], (std::pair<int64_t, int64_t>(18, 61)));
}

TEST_F(DatasetTest, ARunOverAPoorLinkEqualsTheRunOverACleanOne) {
  clients::DatasetRun clean, poor;
  int cuts = 0;
  ASSERT_NO_FATAL_FAILURE(Over(400.0,
                               "delay_ms=5,jitter_ms=3,kbps=8000,cut_every_s=0.3,cut_s=0.05,seed=3",
                               &clean, &poor, &cuts));
  EXPECT_GT(cuts, 0);
  EXPECT_GT(poor.stream_reconnects, 0);
  EXPECT_EQ(poor.rejected, 0u);
  // Nothing lost, nothing applied twice: the same poses, bit for bit.
  ExpectSamePoses(poor, clean);
}

// The link of a poor wireless hop (round trips of 400 +- 200 ms, 256 kbps, a 3-s cut every 10 s):
// every call's handshake outlasts gRPC's 50 ms first connection attempt. The run streams through
// the cuts and its reads after the stream (GetTrajectory) get through: the same poses as clean.
TEST_F(DatasetTest, ARunOverAWirelessHopThatKeepsCuttingEqualsTheCleanRun) {
  clients::DatasetRun clean, poor;
  int cuts = 0;
  ASSERT_NO_FATAL_FAILURE(Over(120.0, "delay_ms=200,jitter_ms=100,kbps=256,cut_every_s=10,cut_s=3",
                               &clean, &poor, &cuts));
  EXPECT_GT(cuts, 0);
  ExpectSamePoses(poor, clean);
}

TEST(DatasetScoringTest, RigidFitRecoversARotationAndTranslation) {
  const core::Pose2 truth{1.5, -2.0, 0.7};
  std::vector<Eigen::Vector2d> from = {{0, 0}, {3, 1}, {-2, 4}, {5, -3}}, to;
  for (const auto& p : from) to.push_back(truth.TransformPoint(p));
  const core::Pose2 fit = clients::FitRigid2d(from, to);
  EXPECT_NEAR(fit.x, truth.x, 1e-12);
  EXPECT_NEAR(fit.y, truth.y, 1e-12);
  EXPECT_NEAR(fit.theta, truth.theta, 1e-12);
}

// Two robots' estimates moved together (the team's frame off) score 0 after the team's fit;
// one robot off against the other keeps its error (the fit is one for the team).
TEST(DatasetScoringTest, TheTeamsFitTakesOutItsFrameAndNothingPerRobot) {
  const core::Pose2 frame{0.4, -0.3, 0.1};
  std::vector<std::vector<clients::TimedPose>> truths(2);
  std::vector<clients::Trajectory> moved(2), one_off(2);
  for (int k = 0; k <= 100; ++k) {
    const double t = 0.1 * k;
    for (int r = 0; r < 2; ++r) {
      const core::Pose2 truth{t * (r + 1), std::sin(t) + 3 * r, 0.0};
      truths[r].push_back({t, truth});
      moved[r].emplace_back(t, frame.Compose(truth));
      one_off[r].emplace_back(t, r == 1 ? core::Pose2{truth.x + 0.5, truth.y, 0.0} : truth);
    }
  }
  for (const double ate : clients::TeamAlignedAte(moved, truths, 0.5)) EXPECT_LT(ate, 1e-9);
  const std::vector<double> apart = clients::TeamAlignedAte(one_off, truths, 0.5);
  EXPECT_GT(apart[0] + apart[1], 0.4);
}

TEST(DatasetScoringTest, LandmarkScoreIsInvariantToARigidMotionOnlyAfterTheFit) {
  std::map<int64_t, Eigen::Vector2d> truth = {{1, {0, 0}}, {2, {4, 0}}, {3, {0, 3}}, {4, {5, 5}}};
  const core::Pose2 moved{0.3, 0.2, 0.05};
  std::vector<core::LandmarkEstimate> map;
  for (const auto& [id, p] : truth) map.push_back({id, id, moved.TransformPoint(p)});
  const auto score = clients::ScoreLandmarks(map, truth);
  EXPECT_EQ(score.scored, 4);
  EXPECT_GT(score.rmse_m, 0.2);
  EXPECT_NEAR(score.rmse_fitted_m, 0.0, 1e-9);
  EXPECT_NEAR(score.rmse_after_scale_fit_m, 0.0, 1e-9);
  EXPECT_NEAR(score.map_scale, 1.0, 1e-12);
  EXPECT_TRUE(score.swapped_identities.empty());
}

TEST(DatasetScoringTest, AMapTooLargeByAScaleIsLeftWithErrorAfterTheRigidFitButNotTheScaleFit) {
  std::map<int64_t, Eigen::Vector2d> truth = {{1, {0, 0}}, {2, {4, 0}}, {3, {0, 3}}, {4, {5, 5}}};
  const core::Pose2 moved{0.3, 0.2, 0.05};
  std::vector<core::LandmarkEstimate> map;
  for (const auto& [id, p] : truth) map.push_back({id, id, moved.TransformPoint(1.05 * p)});
  const auto score = clients::ScoreLandmarks(map, truth);
  EXPECT_GT(score.rmse_fitted_m, 0.05);
  EXPECT_NEAR(score.rmse_after_scale_fit_m, 0.0, 1e-9);
  EXPECT_NEAR(score.map_scale, 1.0 / 1.05, 1e-12);
}

TEST(DatasetScoringTest, ASwappedPairOfIdentitiesIsFoundAndReported) {
  std::map<int64_t, Eigen::Vector2d> truth = {{1, {0, 0}}, {2, {4, 0}}, {3, {0, 3}}, {4, {5, 5}}};
  std::vector<core::LandmarkEstimate> map = {
      {1, 1, {0.1, 0}}, {2, 2, {4, 0.1}}, {3, 3, {5, 5.1}}, {4, 4, {0.1, 3}}};
  std::map<int64_t, Eigen::Vector2d> positions;
  for (const auto& landmark : map) positions[landmark.known_id] = landmark.position;
  const auto swaps = clients::FindSwappedIdentities(positions, truth);
  ASSERT_EQ(swaps.size(), 1u);
  EXPECT_EQ(swaps[0], (std::pair<int64_t, int64_t>(3, 4)));
  EXPECT_GT(clients::ScoreLandmarks(map, truth).rmse_m, 2.0) << "not exchanged unless asked";
  const auto score = clients::ScoreLandmarks(map, truth, swaps);
  ASSERT_EQ(score.swapped_identities.size(), 1u);
  EXPECT_EQ(score.swapped_identities[0], (std::pair<int64_t, int64_t>(3, 4)));
  EXPECT_LT(score.rmse_m, 0.11);
}

TEST(DatasetScoringTest, GpsGlitchesAreJumpsNoCarCouldMake) {
  std::vector<clients::TimedPosition> gps = {
      {0.0, {0, 0}}, {1.0, {5, 0}}, {2.0, {150, 0}}, {3.0, {15, 0}}, {60.0, {400, 0}}};
  const auto glitch = clients::FlagGpsGlitches(gps);
  EXPECT_EQ(glitch, (std::vector<bool>{false, false, true, false, false}));
}

TEST(DatasetScoringTest, GpsScoreSeparatesAWholeMapRotationFromTheRest) {
  // GPS on a 40 m circle; the estimate is the same circle turned 2 deg about the first fix,
  // with the reference point 1 m ahead of the robot.
  const core::Pose2 robot_T_reference{1.0, 0.0, 0.0};
  const core::Pose2 turn = core::Pose2{40.0, 0.0, 0.0}.Compose(
      core::Pose2{0.0, 0.0, core::DegToRad(2.0)}.Compose(core::Pose2{-40.0, 0.0, 0.0}));
  std::vector<clients::TimedPosition> gps;
  clients::Trajectory estimate;
  for (int i = 0; i <= 100; ++i) {
    const double a = 0.05 * i;
    const Eigen::Vector2d fix(40.0 * std::cos(a), 40.0 * std::sin(a));
    gps.push_back({static_cast<double>(i), fix});
    const core::Pose2 reference = turn.Compose({fix.x(), fix.y(), a + core::kPi / 2.0});
    estimate.emplace_back(static_cast<double>(i), reference.Compose(robot_T_reference.Inverse()));
  }
  const auto score = clients::ScoreAgainstGps(estimate, robot_T_reference, gps,
                                              std::vector<bool>(gps.size(), false), 2.0);
  EXPECT_EQ(score.fixes_scored, 101);
  EXPECT_GT(score.rmse_without_glitches_m, 1.0);
  EXPECT_NEAR(score.rmse_after_rigid_fit_m, 0.0, 1e-6);
  EXPECT_NEAR(core::RadToDeg(score.rigid_fit_rotation_rad), -2.0, 1e-6);
  // Turned about the first fix from the start on: the start alignment takes all of it out.
  ASSERT_TRUE(score.rmse_start_aligned_m);
  EXPECT_NEAR(*score.rmse_start_aligned_m, 0.0, 1e-6);
  EXPECT_NEAR(core::RadToDeg(score.start_alignment_rad), -2.0, 1e-6);
}

TEST(DatasetScoringTest, TheStartAlignmentTakesItsRotationFromTheFirstHundredMetresOnly) {
  // A straight 400 m drive along x; the estimate agrees for its first 150 m, then bends 2 deg
  // about x = 150 m: what the start says stays, so the bend's error remains.
  std::vector<clients::TimedPosition> gps;
  clients::Trajectory estimate;
  const core::Pose2 bend = core::Pose2{150.0, 0.0, 0.0}.Compose(
      core::Pose2{0.0, 0.0, core::DegToRad(2.0)}.Compose(core::Pose2{-150.0, 0.0, 0.0}));
  for (int i = 0; i <= 400; ++i) {
    const core::Pose2 truth{static_cast<double>(i), 0.0, 0.0};
    gps.push_back({static_cast<double>(i), truth.translation()});
    estimate.emplace_back(static_cast<double>(i), i <= 150 ? truth : bend.Compose(truth));
  }
  const auto score = clients::ScoreAgainstGps(estimate, core::Pose2{}, gps,
                                              std::vector<bool>(gps.size(), false), 2.0);
  ASSERT_TRUE(score.rmse_start_aligned_m);
  EXPECT_NEAR(score.start_alignment_rad, 0.0, 1e-9);
  EXPECT_NEAR(*score.rmse_start_aligned_m, score.rmse_without_glitches_m, 1e-9);
  EXPECT_GT(score.rmse_without_glitches_m, 2.0);
  // An estimate scored from later on (rsp-eval --score-from-time) does not see the start: no
  // start alignment.
  const clients::Trajectory later(estimate.begin() + 200, estimate.end());
  EXPECT_FALSE(
      clients::ScoreAgainstGps(later, core::Pose2{}, gps, std::vector<bool>(gps.size(), false), 2.0)
          .rmse_start_aligned_m);
}

TEST(DatasetScoringTest, InterpolationStopsAtGapsAndEnds) {
  const clients::Trajectory trajectory = {
      {0.0, {0, 0, 3.0}}, {1.0, {2, 0, -3.0}}, {5.0, {2, 2, 0}}};
  const auto mid = clients::InterpolatePose(trajectory, 0.5, 2.0);
  ASSERT_TRUE(mid);
  EXPECT_DOUBLE_EQ(mid->x, 1.0);
  EXPECT_NEAR(std::abs(mid->theta), core::kPi, 1e-9) << "across +-pi, the short way";
  EXPECT_FALSE(clients::InterpolatePose(trajectory, 3.0, 2.0));
  EXPECT_FALSE(clients::InterpolatePose(trajectory, -0.1, 2.0));
  EXPECT_FALSE(clients::InterpolatePose(trajectory, 5.1, 2.0));
}

TEST(DatasetReaderTest, MissingFilesAndBadRowsAreClearErrors) {
  clients::Dataset dataset;
  core::Status status = clients::ReadVictoriaPark("/nonexistent", {}, &dataset);
  EXPECT_EQ(status.code(), core::StatusCode::kNotFound);
  EXPECT_NE(status.message().find("/nonexistent/odometry.csv"), std::string::npos);
  clients::MrclamOptions reader;
  reader.robot = 6;
  EXPECT_EQ(clients::ReadMrclam(kMrclam, reader, &dataset).code(),
            core::StatusCode::kInvalidArgument);
  std::vector<std::vector<double>> rows;
  const std::string path = ::testing::TempDir() + "/bad_table.csv";
  {
    std::ofstream file(path);
    file << "a,b\n1,2\n3,x\n";
  }
  status = clients::ReadNumericTable(path, 2, &rows);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find(":3:"), std::string::npos) << status.message();
}

// A small MRCLAM folder of our own: robot 1 standing still for 2 s at the origin, two
// landmarks (subjects 6, 7: barcodes 60, 70), and the sightings given.
std::string WriteTinyMrclam(const std::string& name, const std::string& sightings) {
  const std::string dir = ::testing::TempDir() + "/" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/sampled_50Hz");
  std::ofstream(dir + "/Barcodes.dat") << "# Subject # Barcode #\n1 10\n6 60\n7 70\n";
  std::ofstream(dir + "/Landmark_Groundtruth.dat") << "6 2.0 0.0\n7 0.0 2.0\n";
  std::ofstream odometry(dir + "/sampled_50Hz/Robot1_Odometry.dat");
  std::ofstream truth(dir + "/sampled_50Hz/Robot1_Groundtruth.dat");
  for (int i = 0; i <= 100; ++i) {
    odometry << i * 0.02 << " 0 0\n";
    truth << i * 0.02 << " 0 0 0\n";
  }
  std::ofstream(dir + "/sampled_50Hz/Robot1_Measurement.dat") << sightings;
  return dir;
}

TEST(DatasetReaderTest, MrclamSightingsLeftOutAreCountedByReason) {
  const std::string dir = WriteTinyMrclam("rsp_tiny_mrclam",
                                          "-0.5 60 2.0 0.0\n"   // Before the odometry: dropped.
                                          "-0.02 70 2.0 0.3\n"  // Likewise.
                                          "0.0 60 2.0 0.0\n"
                                          "0.5 10 1.0 0.0\n"     // Robot 1's own barcode.
                                          "1.0 70 0.05 0.0\n");  // No range left after the offset.
  clients::MrclamOptions reader;
  reader.robot = 1;
  reader.range_offset_m = 0.09;  // A user's correction: 0.05 m leaves no range.
  clients::Dataset dataset;
  const core::Status status = clients::ReadMrclam(dir, reader, &dataset);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(dataset.dropped.at("sightings_before_first_odometry"), 2);
  EXPECT_EQ(dataset.dropped.at("sightings_of_robots_or_unknown_barcodes"), 1);
  EXPECT_EQ(dataset.dropped.at("sightings_without_positive_range"), 1);
  int sightings = 0;
  for (const auto& message : dataset.messages) {
    if (!message.has_observations()) continue;
    EXPECT_DOUBLE_EQ(message.time(), 0.0);
    sightings += message.observations().observations_size();
  }
  EXPECT_EQ(sightings, 1) << "the t = 0 sighting alone; the early ones were not folded into it";
}

// A report row's first word ("missing" when the row is not there).
std::string Row(const std::string& report, const std::string& key) {
  const size_t at = report.find("\n  " + key + " ");
  if (at == std::string::npos) return "missing";
  std::istringstream line(report.substr(at + key.size() + 3));
  std::string value;
  line >> value;
  return value;
}

// Victoria Park's first 300 s mapped and saved, then 300-450 s on that map: localization from
// the saved pose, from nowhere (relocalization), and continuing the map. Measured with rsp-eval
// on this slice: RMSE against GPS 1.79 m in both localization runs (the map itself is 2.05 m
// off over its own 300 s), lock-on at the first scan, no lock lost; continuing 1.8 m.
TEST(DatasetCommandTest, AVictoriaParkMapIsSavedLocalizedOnFromNowhereAndContinued) {
  const std::string map = ::testing::TempDir() + "/rsp_vp_first_300s.rspmap";
  auto run = [&](std::vector<std::string> args) {
    std::ostringstream out, err;
    args.insert(args.begin(), {"--dataset", "victoria-park", "--data", kVictoriaPark, "--quiet"});
    EXPECT_EQ(clients::RunDatasetEvalCommand(args, out, err), 0) << err.str();
    return out.str();
  };
  const std::string mapped = run({"--until-time", "300", "--save-map", map});
  ASSERT_TRUE(std::filesystem::exists(map)) << mapped;
  const std::vector<std::string> slice = {"--map",        map,  "--from-time", "300",
                                          "--until-time", "450"};
  auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.begin(), slice.begin(), slice.end());
    return extra;
  };
  const std::string located = run(with({"--mode", "localization"}));
  EXPECT_EQ(Row(located, "landmarks"), Row(mapped, "landmarks")) << located;  // Fixed map.
  EXPECT_LT(std::stod(Row(located, "gps_rmse_on_map_without_glitches_m")), 2.5) << located;
  EXPECT_EQ(Row(located, "localization_lost_locks"), "0") << located;

  const std::string found = run(with({"--mode", "localization", "--relocalize"}));
  EXPECT_EQ(Row(found, "localization_state"), "LOCALIZATION_LOCKED") << found;
  EXPECT_LE(std::stoi(Row(found, "localization_scans_until_lock")), 5) << found;
  EXPECT_EQ(Row(found, "localization_lost_locks"), "0") << found;
  EXPECT_LT(std::stod(Row(found, "gps_rmse_after_lock_without_glitches_m")), 2.5) << found;

  const std::string continued = run(with({"--mode", "continue"}));
  EXPECT_GE(std::stoi(Row(continued, "landmarks")), std::stoi(Row(mapped, "landmarks")));
  EXPECT_LT(std::stod(Row(continued, "gps_rmse_without_glitches_m")), 3.0) << continued;
  std::filesystem::remove(map);
}

TEST(DatasetCommandTest, ReportCountsDroppedAndOutOfRangeSightings) {
  // The shipped MRCLAM config's laser reaches 6 m: the 9 m sighting is left out by the session
  // and counted there.
  const std::string dir = WriteTinyMrclam("rsp_tiny_mrclam_report",
                                          "-0.1 60 2.0 0.0\n"
                                          "0.5 60 2.0 0.0\n"
                                          "1.0 70 9.0 0.3\n"
                                          "1.5 70 2.0 0.3\n");
  std::ostringstream out, err;
  ASSERT_EQ(clients::RunDatasetEvalCommand(
                {"--dataset", "mrclam", "--data", dir, "--robot", "1", "--quiet"}, out, err),
            0)
      << err.str();
  const std::string report = out.str();
  EXPECT_EQ(Row(report, "dropped_sightings_before_first_odometry"), "1") << report;
  EXPECT_EQ(Row(report, "observations_out_of_range"), "1") << report;
  EXPECT_EQ(Row(report, "observations"), "2") << report;
}

// Three simulated robots on Case Study One's loop (rsp-eval --dataset simulated --robots 3),
// two laps, through a local rsp-server: alone, in one team session with one map, and with their
// sightings of each other. Measured: ATE alone 0.0116 0.0106 0.0067 m, one map 0.0065 0.0066
// 0.0064, with sightings 0.0025 0.0022 0.0024.
void ExpectThreeSimulatedRobotsInOneSessionBeatEachRobotAlone(const std::string& algorithm) {
  auto run = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"--dataset", "simulated", "--robots",    "3",      "--laps",
                                     "2",         "--quiet",   "--algorithm", algorithm};
    args.insert(args.end(), extra.begin(), extra.end());
    std::ostringstream out, err;
    EXPECT_EQ(clients::RunDatasetEvalCommand(args, out, err), 0) << err.str();
    return out.str();
  };
  const std::string alone = run({});
  const std::string one_map = run({"--team", "--no-sightings"});
  const std::string sighted = run({"--team"});
  EXPECT_EQ(Row(sighted, "robots"), "3") << sighted;
  EXPECT_GT(std::stoi(Row(sighted, "team_sightings_applied")),
            0.95 * std::stoi(Row(sighted, "team_robot_sightings")))
      << sighted;
  EXPECT_EQ(Row(one_map, "team_sightings_applied"), "0") << one_map;
  for (const std::string robot : {"robot1_", "robot2_", "robot3_"}) {
    EXPECT_EQ(Row(sighted, robot + "landmarks"), "10") << sighted;  // One map of the ten posts.
    const double ate_alone = std::stod(Row(alone, robot + "ate_rmse_m"));
    const double ate_one_map = std::stod(Row(one_map, robot + "ate_rmse_m"));
    const double ate_sighted = std::stod(Row(sighted, robot + "ate_rmse_m"));
    EXPECT_LT(ate_sighted, ate_one_map) << robot << "\n" << sighted;
    EXPECT_LT(ate_sighted, 0.6 * ate_alone) << robot << "\n" << alone;
    EXPECT_LT(ate_sighted, 0.005) << robot;
    // One rigid fit of the whole team can only take out what the team's frame is off.
    EXPECT_LE(std::stod(Row(sighted, robot + "team_aligned_ate_rmse_m")), ate_sighted + 1e-3)
        << sighted;
  }
}

TEST(DatasetCommandTest, ThreeSimulatedRobotsInOneSessionBeatEachRobotAlone) {
  ExpectThreeSimulatedRobotsInOneSessionBeatEachRobotAlone("ekf");
  std::ostringstream out, err;
  EXPECT_EQ(
      clients::RunDatasetEvalCommand(
          {"--dataset", "simulated", "--robots", "3", "--team", "--unknown-starts", "4"}, out, err),
      2);
  EXPECT_NE(err.str().find("the team has robots 1 to 3"), std::string::npos) << err.str();
}

// The smoother's team through the service: a keyframe chain per robot in one graph.
TEST(DatasetCommandTest, ThreeSimulatedSmootherRobotsInOneSessionBeatEachRobotAlone) {
  ExpectThreeSimulatedRobotsInOneSessionBeatEachRobotAlone("smoother");
}

// The compressed EKF through the service (rsp-eval, a local rsp-server, the shipped config with
// `ekf { compressed {} }` and 50 m areas): Victoria Park's first 600 scans give the full EKF's
// figures to the printed digit.
TEST(DatasetCommandTest, ACompressedEkfSessionGivesTheFullEkfsFigures) {
  const std::string config = ::testing::TempDir() + "/rsp_compressed_vp.textproto";
  {
    std::ofstream file(config);
    file << clients::EmbeddedConfig("victoria_park")
         << "\nekf { compressed { enabled: true area_radius_m: 50 } }\n";
  }
  auto run = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"--dataset",   "victoria-park", "--data", kVictoriaPark,
                                     "--max-scans", "600",           "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::ostringstream out, err;
    EXPECT_EQ(clients::RunDatasetEvalCommand(args, out, err), 0) << err.str();
    return out.str();
  };
  const std::string full = run({});
  const std::string compressed = run({"--config", config});
  for (const char* figure : {"landmarks", "matched_observations", "gps_rmse_without_glitches_m",
                             "gps_rmse_after_rigid_fit_m", "health_state", "nis_mean"}) {
    EXPECT_EQ(Row(compressed, figure), Row(full, figure)) << figure << "\n" << compressed;
  }
  EXPECT_GT(std::stoi(Row(full, "landmarks")), 50) << full;
  // The server takes the block: an area smaller than the laser's 40 m view is refused.
  {
    std::ofstream file(config);
    file << clients::EmbeddedConfig("victoria_park")
         << "\nekf { compressed { enabled: true area_radius_m: 10 } }\n";
  }
  std::ostringstream out, err;
  EXPECT_NE(clients::RunDatasetEvalCommand({"--dataset", "victoria-park", "--data", kVictoriaPark,
                                            "--max-scans", "10", "--quiet", "--config", config},
                                           out, err),
            0);
  EXPECT_NE(err.str().find("would hold less than the laser sees"), std::string::npos) << err.str();
  std::filesystem::remove(config);
}

TEST(DatasetCommandTest, RawVictoriaParkWithoutReferenceRunsAndSaysSo) {
  // The data without tree_detections.csv: links to the shared files, nothing copied.
  const std::string dir = ::testing::TempDir() + "/rsp_vp_no_reference";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  for (const char* file : {"odometry.csv", "gps.csv", "laser_raw_first2000.csv"}) {
    std::filesystem::create_symlink(kVictoriaPark + "/" + file, dir + "/" + file);
  }
  std::ostringstream out, err;
  ASSERT_EQ(clients::RunDatasetEvalCommand(
                {"--dataset", "victoria-park-raw", "--data", dir, "--max-scans", "40", "--quiet"},
                out, err),
            0)
      << err.str();
  EXPECT_NE(out.str().find("no reference"), std::string::npos) << out.str();
  EXPECT_EQ(out.str().find("extraction_recall"), std::string::npos) << out.str();
  // The processed dataset's observations are the detections: there they stay required.
  std::ostringstream out2, err2;
  EXPECT_NE(clients::RunDatasetEvalCommand(
                {"--dataset", "victoria-park", "--data", dir, "--max-scans", "40", "--quiet"}, out2,
                err2),
            0);
  EXPECT_NE(err2.str().find("tree_detections.csv"), std::string::npos) << err2.str();
  std::filesystem::remove_all(dir);
}

TEST(DatasetCommandTest, OutDirIsMadeAndFilledWithTheRunsCsv) {
  const std::string dir = ::testing::TempDir() + "/rsp_out_dir_test/nested";
  std::filesystem::remove_all(::testing::TempDir() + "/rsp_out_dir_test");
  std::ostringstream out, err;
  const int code =
      clients::RunDatasetEvalCommand({"--dataset", "victoria-park", "--data", kVictoriaPark,
                                      "--max-scans", "50", "--quiet", "--out-dir", dir},
                                     out, err);
  ASSERT_EQ(code, 0) << err.str();
  EXPECT_TRUE(std::filesystem::exists(dir + "/victoria-park_trajectory.csv"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/victoria-park_errors.csv"));
  std::filesystem::remove_all(::testing::TempDir() + "/rsp_out_dir_test");
}

// The program, as a user runs it: build/bin/rsp-eval starts the rsp-server beside it, and the
// figures are the ones the same run gives through a server the test started itself.
TEST_F(DatasetTest, TheRspEvalProgramStartsTheServerBesideItWithTheSameFigures) {
  const std::string json = ::testing::TempDir() + "/rsp_eval_local_server.json";
  std::filesystem::remove(json);
  const std::string command = std::string("env PATH=/usr/bin:/bin '") + RSP_EVAL_BINARY +
                              "' --dataset victoria-park --data '" + kVictoriaPark +
                              "' --max-scans 200 --quiet --json '" + json + "' > /dev/null";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  std::ifstream in(json);
  const std::string local((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ostringstream out, err;
  ASSERT_EQ(clients::RunDatasetEvalCommand(
                {"--dataset", "victoria-park", "--data", kVictoriaPark, "--max-scans", "200",
                 "--quiet", "--server", address(), "--json", json + ".remote"},
                out, err),
            0)
      << err.str();
  std::ifstream remote_in(json + ".remote");
  const std::string remote((std::istreambuf_iterator<char>(remote_in)),
                           std::istreambuf_iterator<char>());
  auto figure = [](const std::string& text, const std::string& key) {
    const size_t at = text.find("\"" + key + "\":");
    return at == std::string::npos ? std::string("missing")
                                   : text.substr(at, text.find_first_of(",}", at) - at);
  };
  EXPECT_NE(local.find("\"local process\""), std::string::npos) << local;
  for (const char* key : {"gps_rmse_without_glitches_m", "landmarks", "matched_observations"}) {
    EXPECT_EQ(figure(local, key), figure(remote, key)) << key;
    EXPECT_NE(figure(local, key), "missing") << key << "\n" << local;
  }
}

TEST(DatasetCommandTest, WithoutAServerProgramItSaysWhatToDo) {
  std::ostringstream out, err;
  EXPECT_EQ(clients::RunDatasetEvalCommand(
                {"--dataset", "victoria-park", "--data", kVictoriaPark, "--max-scans", "10",
                 "--quiet", "--server-binary", "/bin/true"},
                out, err),
            1);
  EXPECT_NE(err.str().find("starting a local server"), std::string::npos) << err.str();
}

TEST(DatasetCommandTest, MrclamAssociationModesAreChosenByName) {
  std::ostringstream out, err;
  ASSERT_EQ(clients::RunDatasetEvalCommand({"--dataset", "mrclam", "--data", kMrclam, "--robot",
                                            "2", "--association", "joint", "--max-time", "60"},
                                           out, err),
            0)
      << err.str();
  EXPECT_NE(out.str().find("joint-compatibility"), std::string::npos) << out.str();
  std::ostringstream bad_out, bad_err;
  EXPECT_EQ(
      clients::RunDatasetEvalCommand(
          {"--dataset", "mrclam", "--data", kMrclam, "--association", "fuzzy"}, bad_out, bad_err),
      2);
  EXPECT_NE(bad_err.str().find("--association: fuzzy not in {known,unknown,joint}"),
            std::string::npos)
      << bad_err.str();
}

TEST(LinkSpecTest, ParsesAWirelessLinkAndRejectsNonsense) {
  clients::LinkOptions options;
  ASSERT_TRUE(
      clients::ParseLinkSpec("delay_ms=50,jitter_ms=20,kbps=1000,cut_every_s=30,cut_s=2", &options)
          .ok());
  EXPECT_DOUBLE_EQ(options.delay_s, 0.030);
  EXPECT_DOUBLE_EQ(options.jitter_s, 0.040);
  EXPECT_DOUBLE_EQ(options.bandwidth_bytes_per_s, 125000.0);
  EXPECT_DOUBLE_EQ(options.cut_every_s, 30.0);
  EXPECT_DOUBLE_EQ(options.cut_duration_s, 2.0);
  EXPECT_FALSE(clients::ParseLinkSpec("delay_ms=fast", &options).ok());
  EXPECT_FALSE(clients::ParseLinkSpec("latency=5", &options).ok());
  EXPECT_FALSE(clients::ParseLinkSpec("delay_ms=5,jitter_ms=10", &options).ok());
}

}  // namespace
}  // namespace rsp::testing
