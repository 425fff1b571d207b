#include "core/filter/mpf_slam.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "core/filter/particle_filter_test_support.h"
#include "core/motion/motion_models.h"

namespace rsp::core {
namespace {

using testing::FilterState;
using testing::kSensor;
using testing::Observe;

MpfSlam MakeMpf(uint64_t seed, const Pose2& start = {},
                NoiseDistributionType law = NoiseDistributionType::kGaussian,
                double resample_ess_fraction = 0.5) {
  ParticleOptions options;
  options.seed = seed;
  options.noise.type = law;
  options.resample_ess_fraction = resample_ess_fraction;
  return MpfSlam({start, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
                 MotionNoiseOptions{}, kSensor, options, 2.0);
}

// Drives 2 m along x past three posts, observing each every 0.1 m; returns the final state.
FilterState Drive(MpfSlam* mpf, uint64_t noise_seed) {
  const std::vector<Eigen::Vector2d> posts = {{1.0, 1.0}, {2.0, -1.0}, {3.0, 0.8}};
  Random noise(noise_seed);
  Pose2 truth;
  std::vector<int64_t> ids;
  for (const auto& post : posts) ids.push_back(mpf->AddLandmark(Observe(truth, post, &noise)));
  for (int step = 0; step < 20; ++step) {
    mpf->Predict({0.1, 0.0}, 0.5);
    truth.x += 0.1;
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t j = 0; j < posts.size(); ++j) {
      observations.push_back(Observe(truth, posts[j], &noise));
      matches.push_back({static_cast<int>(j), ids[j], 0.0});
    }
    mpf->Update(observations, matches);
  }
  return {mpf->pose(), mpf->landmarks()};
}

TEST(MpfSlamTest, SameSeedSameInputGivesBitIdenticalOutput) {
  MpfSlam a = MakeMpf(3), b = MakeMpf(3), c = MakeMpf(4);
  const FilterState ea = Drive(&a, 1), eb = Drive(&b, 1), ec = Drive(&c, 1);
  EXPECT_EQ(ea.pose.pose.vector(), eb.pose.pose.vector());
  EXPECT_EQ(ea.pose.covariance, eb.pose.covariance);
  ASSERT_EQ(ea.landmarks.size(), eb.landmarks.size());
  for (size_t k = 0; k < ea.landmarks.size(); ++k) {
    EXPECT_EQ(ea.landmarks[k].position, eb.landmarks[k].position);
    EXPECT_EQ(ea.landmarks[k].covariance, eb.landmarks[k].covariance);
  }
  EXPECT_NE(ea.pose.pose.vector(), ec.pose.pose.vector());
}

TEST(MpfSlamTest, TracksTheRobotAndMapsThePosts) {
  MpfSlam mpf = MakeMpf(1);
  const FilterState estimate = Drive(&mpf, 2);
  EXPECT_NEAR(estimate.pose.pose.x, 2.0, 0.02);
  EXPECT_NEAR(estimate.pose.pose.y, 0.0, 0.02);
  ASSERT_EQ(estimate.landmarks.size(), 3u);
  EXPECT_LT((estimate.landmarks[0].position - Eigen::Vector2d(1.0, 1.0)).norm(), 0.03);
  EXPECT_LT((estimate.landmarks[1].position - Eigen::Vector2d(2.0, -1.0)).norm(), 0.03);
  EXPECT_LT((estimate.landmarks[2].position - Eigen::Vector2d(3.0, 0.8)).norm(), 0.03);
  for (const auto& landmark : estimate.landmarks) {
    EXPECT_EQ(mpf.landmark_particles(landmark.id).size(), 10u);
    EXPECT_GT(landmark.covariance.determinant(), 0.0);
  }
  const double ess = *mpf.effective_sample_size();
  EXPECT_GE(ess, 1.0);
  EXPECT_LE(ess, 100.0 + 1e-9);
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

TEST(MpfSlamTest, RemovedLandmarksAreForgottenAndIdsNotReused) {
  MpfSlam mpf = MakeMpf(1);
  const int64_t a = mpf.AddLandmark(Observe({}, {1.0, 0.0}, nullptr));
  const int64_t b = mpf.AddLandmark(Observe({}, {2.0, 0.0}, nullptr));
  mpf.RemoveLandmark(a);
  EXPECT_EQ(mpf.landmark_count(), 1);
  EXPECT_TRUE(mpf.LandmarksNearSensor(5.0) == std::vector<int64_t>{b});
  const int64_t c = mpf.AddLandmark(Observe({}, {3.0, 0.0}, nullptr));
  EXPECT_GT(c, b);
}

}  // namespace
}  // namespace rsp::core
