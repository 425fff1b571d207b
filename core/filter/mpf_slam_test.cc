#include "core/filter/mpf_slam.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "core/motion/motion_models.h"
#include "core/testing/particle_filter_testing.h"

namespace rsp::core {
namespace {

using testing::FilterState;
using testing::kSensor;
using testing::Observe;

MpfSlam MakeMpf(uint64_t seed, const Pose2& start = {},
                NoiseDistributionType law = NoiseDistributionType::kGaussian,
                double resample_ess_fraction = 0.5, ParticleOptions options = {}) {
  options.seed = seed;
  options.noise.type = law;
  options.resample_ess_fraction = resample_ess_fraction;
  return MpfSlam({start, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
                 MotionNoiseOptions{}, kSensor, options, 2.0);
}

// MPF's drive: one prediction of 0.5 s per 0.1 m.
FilterState Drive(MpfSlam* mpf, uint64_t noise_seed) {
  return testing::Drive(mpf, noise_seed, 1, 0.5);
}

TEST(MpfSlamTest, ReportsTheWeightedMeanOfAllParticlesNotTheHeaviestOne) {
  MpfSlam mpf = MakeMpf(5);
  Drive(&mpf, 3);
  const PoseMoments moments = WeightedPoseMoments(mpf.pose_particles(), mpf.pose_log_weights());
  EXPECT_EQ(mpf.pose().pose.vector(), moments.mean.vector());
  EXPECT_EQ(mpf.pose().covariance, moments.covariance);
  EXPECT_GT(mpf.pose().covariance.trace(), 0.0);
}

TEST(MpfSlamTest, PredictionMovesOnlyThePoseFilter) {
  MpfSlam mpf = MakeMpf(2);
  Drive(&mpf, 4);
  const std::vector<LandmarkEstimate> before = mpf.landmarks();
  const Pose2 pose_before = mpf.pose().pose;
  for (int i = 0; i < 10; ++i) mpf.Predict({0.05, 0.01}, 0.01);
  const std::vector<LandmarkEstimate> after = mpf.landmarks();
  ASSERT_EQ(before.size(), after.size());
  for (size_t k = 0; k < before.size(); ++k) EXPECT_EQ(before[k].position, after[k].position);
  EXPECT_NEAR(mpf.pose().pose.x - pose_before.x, 0.5, 0.02);
}

TEST(MpfSlamTest, StudentTNoiseMovesThePoseLessOnAnOutlier) {
  // One observation 0.3 m off its landmark (a wrong association): the Gaussian law hands the
  // weight to the few particles that explain it best; Student-t's tails keep the cloud.
  double ess[2], jump[2];
  int law_index = 0;
  for (const auto law : {NoiseDistributionType::kGaussian, NoiseDistributionType::kStudentT}) {
    MpfSlam mpf = MakeMpf(8, {}, law);
    Drive(&mpf, 5);
    const Pose2 before = mpf.pose().pose;
    const Pose2 truth{2.0, 0.0, 0.0};
    RangeBearing outlier = Observe(truth, {3.0, 1.1}, nullptr);  // The post is at (3, 0.8).
    const int64_t id = mpf.landmarks()[2].id;
    mpf.Update({outlier}, {{0, id, 0.0}});
    ess[law_index] = *mpf.effective_sample_size();
    jump[law_index] = (mpf.pose().pose.translation() - before.translation()).norm();
    ++law_index;
  }
  std::printf("after the outlier: ESS gaussian %.1f student-t %.1f, jump %.4f / %.4f m\n", ess[0],
              ess[1], jump[0], jump[1]);
  EXPECT_LT(5.0 * jump[1], jump[0]);
}

TEST(MpfSlamTest, SightingsFromOnePoseCountOnceWithIndependentSightings) {
  // A robot standing still sees one post 50 times: the same pose error in every sighting. The
  // paper's MPF multiplies its ten landmark weights 50 times and collapses the landmark; with
  // independent_sighting_m no motion means no new evidence, and the landmark keeps its spread.
  double trace[2];
  for (const double independent_sighting_m : {0.0, 0.5}) {
    ParticleOptions options;
    options.independent_sighting_m = independent_sighting_m;
    MpfSlam mpf({{}, Eigen::Vector3d(1e-2, 1e-2, 1e-3).asDiagonal()},
                std::make_shared<OdometryModel>(), MotionNoiseOptions{}, kSensor, options, 2.0);
    Random noise(3);
    const Eigen::Vector2d post(2.0, 0.5);
    const int64_t id = mpf.AddLandmark(Observe({}, post, &noise));
    const double before = mpf.landmarks()[0].covariance.trace();
    for (int k = 0; k < 50; ++k)
      ASSERT_TRUE(mpf.Update({Observe({}, post, &noise)}, {{0, id, 0.0}}).ok());
    trace[independent_sighting_m > 0.0] = mpf.landmarks()[0].covariance.trace() / before;
  }
  std::printf(
      "landmark covariance after 50 sightings from one pose: %.4f (paper), %.4f of before\n",
      trace[0], trace[1]);
  EXPECT_LT(trace[0], 0.2);
  EXPECT_NEAR(trace[1], 1.0, 1e-9);
}

TEST(MpfSlamTest, ATimeBudgetBoundsThePoseParticles) {
  // A budget no update can meet sends the count to min_pose_particles; one every update meets
  // keeps pose_particles. The count survives a snapshot.
  for (const double max_scan_ms : {1e-9, 1e6}) {
    ParticleOptions options;
    options.max_scan_ms = max_scan_ms;
    options.min_pose_particles = 12;
    MpfSlam mpf = MakeMpf(4, {}, NoiseDistributionType::kGaussian, 0.5, options);
    Drive(&mpf, 6);
    EXPECT_EQ(*mpf.pose_particle_count(), max_scan_ms < 1.0 ? 12 : 100) << max_scan_ms;
    EXPECT_EQ(mpf.pose_particles().size(), mpf.pose_log_weights().size());
    StateWriter out;
    ASSERT_TRUE(mpf.SaveState(&out));
    MpfSlam loaded = MakeMpf(4, {}, NoiseDistributionType::kGaussian, 0.5, options);
    StateReader in(out.bytes());
    ASSERT_TRUE(loaded.LoadState(&in).ok());
    EXPECT_EQ(loaded.pose_particle_count(), mpf.pose_particle_count());
    EXPECT_EQ(loaded.pose().pose.vector(), mpf.pose().pose.vector());
  }
}

TEST(MpfSlamTest, WithoutABudgetTheParticleCountStays) {
  MpfSlam mpf = MakeMpf(4);
  Drive(&mpf, 6);
  EXPECT_EQ(*mpf.pose_particle_count(), 100);
}

}  // namespace
}  // namespace rsp::core
