#include "core/map/revisit_recognizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

#include "core/common/angle.h"
#include "core/filter/random.h"
#include "core/pipeline/slam_pipeline.h"

namespace rsp::core {
namespace {

// A blind loop: the robot crosses a field of posts, leaves it for a 64-m loop where it sees
// nothing while its odometry turns 3 % short, and crosses the field again. Its pose covariance
// (the shipped-style small odometry noise) cannot cover the drift, so the gate sends the second
// crossing's sightings to new landmarks: doubles.
struct BlindLoopRun {
  std::unique_ptr<SlamPipeline> pipeline;
  Pose2 truth;
};

// `restore_at_step`: the pipeline is saved there and the rest of the run goes to a new one
// loaded from those bytes.
// `loops`: blind loops driven, each followed by a crossing of the field.
BlindLoopRun DriveBlindLoop(const std::vector<Eigen::Vector2d>& posts, bool revisits,
                            Algorithm algorithm = Algorithm::kEkf, int restore_at_step = -1,
                            int loops = 1, bool merge_doubles = false) {
  PipelineOptions options;
  options.algorithm = algorithm;
  options.laser.max_range_m = 6.0;
  options.association.mode = AssociationMode::kJointCompatibility;
  options.association.search_radius_m = 6.0;
  options.maintenance.drop_confirmed_after_misses = 0;
  options.revisits.enabled = revisits;
  options.maintenance.merge_doubles = merge_doubles;
  std::unique_ptr<SlamPipeline> pipeline;
  const Status created = SlamPipeline::Create(
      options, {Pose2{-3.0, 0.0, 0.0}, Eigen::Matrix3d::Identity() * 1e-6}, &pipeline);
  EXPECT_TRUE(created.ok()) << created.message();
  Random random(7);
  Pose2 truth{-3.0, 0.0, 0.0}, odometry = truth;
  double t = 0;
  int steps = 0;
  const auto step = [&](double distance, double turn) {
    if (steps++ == restore_at_step) {
      StateWriter out;
      EXPECT_TRUE(pipeline->SaveState(&out));
      std::unique_ptr<SlamPipeline> restored;
      EXPECT_TRUE(SlamPipeline::Create(options, {}, &restored).ok());
      StateReader in(out.bytes());
      in.set_layout(kStateLayout);
      EXPECT_TRUE(restored->LoadState(&in).ok());
      pipeline = std::move(restored);
    }
    truth = truth.Compose({distance * std::cos(turn / 2), distance * std::sin(turn / 2), turn});
    const double seen = turn * 0.97;  // The odometry's turn error.
    odometry =
        odometry.Compose({distance * std::cos(seen / 2), distance * std::sin(seen / 2), seen});
    t += 0.1;
    EXPECT_TRUE(pipeline->AddOdometry({t, odometry}).ok());
    ObservationSet set{t, {}};
    for (const Eigen::Vector2d& post : posts) {
      const Eigen::Vector2d local = truth.Inverse().TransformPoint(post);
      const double range = local.norm();
      if (range > 5.5 || range < 0.3 || std::abs(std::atan2(local.y(), local.x())) > 1.4) continue;
      RangeBearing z;
      z.range = range + 0.01 * StandardNormal(random);
      z.bearing = std::atan2(local.y(), local.x()) + 0.005 * StandardNormal(random);
      z.covariance = Eigen::Vector2d(1e-4, 2.5e-5).asDiagonal();
      set.observations.push_back(z);
    }
    EXPECT_TRUE(pipeline->AddObservations(set).ok());
  };
  const auto half_circle = [&] {  // Radius 8 m, to the left.
    for (int k = 0; k < 251; ++k) step(0.1, kPi / 251);
  };
  for (int k = 0; k < 140; ++k) step(0.1, 0.0);  // Across the field: x -3 -> 11.
  for (int loop = 0; loop < loops; ++loop) {
    // The blind loop back to the start, 8 m and more from the field.
    half_circle();
    for (int k = 0; k < 140; ++k) step(0.1, 0.0);
    half_circle();
    for (int k = 0; k < 140; ++k) step(0.1, 0.0);  // Across the field again.
  }
  pipeline->Finish();
  return {std::move(pipeline), truth};
}

// Eight posts in an irregular field: no two pairs of them the same distance apart.
const std::vector<Eigen::Vector2d> kField = {{0.0, 1.2}, {1.5, -1.8}, {2.7, 2.3}, {4.1, -0.4},
                                             {5.3, 1.9}, {6.2, -2.6}, {7.6, 0.7}, {8.9, -1.1}};

int Confirmed(const SlamPipeline& pipeline) {
  return static_cast<int>(pipeline.confirmed_landmarks().size());
}

TEST(RevisitRecognizerTest, ABlindLoopIsRecognisedAndItsDoublesDropped) {
  const BlindLoopRun before = DriveBlindLoop(kField, /*revisits=*/false);
  EXPECT_GT(Confirmed(*before.pipeline), 10) << "the world no longer makes doubles";
  const double error_before =
      (before.pipeline->pose().pose.translation() - before.truth.translation()).norm();

  const BlindLoopRun after = DriveBlindLoop(kField, /*revisits=*/true);
  const RevisitCounts& counts = *after.pipeline->revisit_counts();
  EXPECT_GE(counts.recognised, 1);
  EXPECT_GT(counts.largest_correction_m, 0.5);
  EXPECT_EQ(Confirmed(*after.pipeline), static_cast<int>(kField.size()));
  const double error_after =
      (after.pipeline->pose().pose.translation() - after.truth.translation()).norm();
  EXPECT_LT(error_after, 0.3);
  // 0.56 m moved, 88 scans before the end: the health state says so.
  const ConsistencyReport& health = after.pipeline->consistency();
  EXPECT_EQ(health.state, HealthState::kDegraded);
  EXPECT_NE(health.reason.find("a recognised revisit moved the pose"), std::string::npos)
      << health.reason;
  std::printf("doubles: %d -> %d landmarks for %zu; final error %.2f -> %.2f m; %s\n",
              Confirmed(*before.pipeline), Confirmed(*after.pipeline), kField.size(), error_before,
              error_after, after.pipeline->last_revisit().c_str());
}

// The smoother: the revisit's matches become factors to the old landmarks, the doubles are
// dropped, and the full optimization that a match to old landmarks starts does the rest.
TEST(RevisitRecognizerTest, TheSmootherTooRecognisesTheBlindLoop) {
  const BlindLoopRun before = DriveBlindLoop(kField, false, Algorithm::kSmoother);
  EXPECT_GT(Confirmed(*before.pipeline), 10) << "the world no longer makes doubles";
  const BlindLoopRun after = DriveBlindLoop(kField, true, Algorithm::kSmoother);
  EXPECT_GE(after.pipeline->revisit_counts()->recognised, 1);
  EXPECT_EQ(Confirmed(*after.pipeline), static_cast<int>(kField.size()));
  const double error =
      (after.pipeline->pose().pose.translation() - after.truth.translation()).norm();
  EXPECT_LT(error, 0.3);
  std::printf("smoother: %d -> %d landmarks for %zu; final error %.2f m\n",
              Confirmed(*before.pipeline), Confirmed(*after.pipeline), kField.size(), error);
}

// Without revisit recognition, three blind loops map the field four times over, each copy seen
// on its own crossing only: the older twins are predicted in view and missed while the younger
// are seen, so the pairs are suspected (replaced twins) and the state is DEGRADED. With
// merge_doubles the smoother merges them, each merge tested on a fully optimized copy: the first
// merges correct the pose mid-crossing, the rest of the field is then associated right, and the
// run ends with the eight posts, on the truth, DEGRADED for the correction a merge applied.
TEST(RevisitRecognizerTest, ABlindLoopDrivenThriceMakesSuspectsTheSmootherMerges) {
  const BlindLoopRun doubled = DriveBlindLoop(kField, false, Algorithm::kSmoother, -1, 3);
  EXPECT_GT(Confirmed(*doubled.pipeline), 3 * static_cast<int>(kField.size()));
  EXPECT_GT(doubled.pipeline->consistency().suspected_doubles, 0);
  EXPECT_NE(doubled.pipeline->consistency().reason.find("look mapped twice"), std::string::npos)
      << doubled.pipeline->consistency().reason;

  const BlindLoopRun merged = DriveBlindLoop(kField, false, Algorithm::kSmoother, -1, 3, true);
  const MapMaintenanceCounts& counts = merged.pipeline->maintenance_counts();
  EXPECT_GE(counts.merged, 1);
  EXPECT_EQ(Confirmed(*merged.pipeline), static_cast<int>(kField.size()));
  const double error =
      (merged.pipeline->pose().pose.translation() - merged.truth.translation()).norm();
  EXPECT_LT(error, 0.3);
  const ConsistencyReport& health = merged.pipeline->consistency();
  EXPECT_EQ(health.state, HealthState::kDegraded);
  EXPECT_NE(health.reason.find("a merge of doubles moved the pose"), std::string::npos)
      << health.reason;
  std::printf(
      "three blind loops, smoother: %d -> %d landmarks for %zu (%lld merged, %lld "
      "refused); final error %.2f m\n",
      Confirmed(*doubled.pipeline), Confirmed(*merged.pipeline), kField.size(),
      static_cast<long long>(counts.merged), static_cast<long long>(counts.merges_refused), error);
  // The EKF's merges are untested and leave it 1.2 m off; each moves the pose less than
  // degraded_correction_m, but summed within the memory they keep the state DEGRADED.
  const BlindLoopRun ekf = DriveBlindLoop(kField, false, Algorithm::kEkf, -1, 3, true);
  EXPECT_EQ(ekf.pipeline->consistency().state, HealthState::kDegraded);
  EXPECT_NE(ekf.pipeline->consistency().reason.find("with the corrections before it"),
            std::string::npos)
      << ekf.pipeline->consistency().reason;
  std::printf("three blind loops, EKF merges: %d landmarks, %.2f m off, %s\n",
              Confirmed(*ekf.pipeline),
              (ekf.pipeline->pose().pose.translation() - ekf.truth.translation()).norm(),
              ekf.pipeline->consistency().reason.c_str());
}

// A session's snapshot taken while the revisit's window fills (the robot back at the field):
// the restored pipeline recognises it as the uninterrupted one does, bit for bit.
TEST(RevisitRecognizerTest, ASnapshotMidRevisitGoesOnAsTheUninterruptedRun) {
  const BlindLoopRun whole = DriveBlindLoop(kField, true);
  const BlindLoopRun restored = DriveBlindLoop(kField, true, Algorithm::kEkf, 815);
  EXPECT_EQ(restored.pipeline->revisit_counts()->recognised,
            whole.pipeline->revisit_counts()->recognised);
  EXPECT_EQ(restored.pipeline->pose().pose.vector(), whole.pipeline->pose().pose.vector());
  EXPECT_EQ(restored.pipeline->last_revisit(), whole.pipeline->last_revisit());
  EXPECT_EQ(Confirmed(*restored.pipeline), Confirmed(*whole.pipeline));
}

// A square grid: every shift by its spacing matches as well as the truth, so no match is
// unambiguous and the recogniser refuses them all (the doubles stay, and are not made worse).
TEST(RevisitRecognizerTest, ASymmetricFieldIsRefused) {
  std::vector<Eigen::Vector2d> grid;
  for (int i = 0; i < 5; ++i) {
    for (int j = -1; j <= 1; ++j) grid.emplace_back(2.0 * i, 2.0 * j);
  }
  const BlindLoopRun run = DriveBlindLoop(grid, /*revisits=*/true);
  const RevisitCounts& counts = *run.pipeline->revisit_counts();
  EXPECT_EQ(counts.recognised, 0) << run.pipeline->last_revisit();
  EXPECT_GT(counts.refused_ambiguous, 0);
  EXPECT_GT(counts.searches, 0);
}

TEST(RevisitRecognizerTest, OptionsOutOfRangeAreRefusedNamingTheField) {
  RevisitOptions options;
  options.draws = 0;
  EXPECT_NE(options.Validate().message().find("revisits.draws"), std::string::npos);
  options = {};
  options.max_false_match_probability = 1.0;
  EXPECT_NE(options.Validate().message().find("max_false_match_probability"), std::string::npos);
  PipelineOptions pipeline;
  pipeline.algorithm = Algorithm::kMpf;
  pipeline.revisits.enabled = true;
  EXPECT_NE(pipeline.Validate().message().find("particle filters"), std::string::npos);
}

}  // namespace
}  // namespace rsp::core
