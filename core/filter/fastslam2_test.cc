#include "core/filter/fastslam2.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "core/filter/particle_filter_test_support.h"
#include "core/motion/motion_models.h"

namespace rsp::core {
namespace {

using testing::FilterState;
using testing::kSensor;
using testing::Observe;

FastSlam2 MakeFastSlam(uint64_t seed, int particles = 100) {
  ParticleOptions options;
  options.seed = seed;
  options.pose_particles = particles;
  return FastSlam2({{}, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
                   MotionNoiseOptions{}, kSensor, options, 9.21, 2.0);
}

const std::vector<Eigen::Vector2d> kPosts = {{1.0, 1.0}, {2.0, -1.0}, {3.0, 0.8}};

// Drives 2 m along x past three posts, observing each every 0.1 m (matches given in `order`).
FilterState Drive(FastSlam2* filter, uint64_t noise_seed, bool cross_matches = false) {
  Random noise(noise_seed);
  Pose2 truth;
  std::vector<int64_t> ids;
  for (const auto& post : kPosts) ids.push_back(filter->AddLandmark(Observe(truth, post, &noise)));
  for (int step = 0; step < 20; ++step) {
    for (int tick = 0; tick < 10; ++tick) filter->Predict({0.01, 0.0}, 0.01);
    truth.x += 0.1;
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t j = 0; j < kPosts.size(); ++j) {
      observations.push_back(Observe(truth, kPosts[j], &noise));
      // Crossed: the shared association swaps the first two (a wrong global hypothesis).
      const size_t landmark = cross_matches && j < 2 ? 1 - j : j;
      matches.push_back({static_cast<int>(j), ids[landmark], 0.0});
    }
    filter->Update(observations, matches);
  }
  return {filter->pose(), filter->landmarks()};
}

TEST(FastSlam2Test, SameSeedSameInputGivesBitIdenticalOutput) {
  FastSlam2 a = MakeFastSlam(3), b = MakeFastSlam(3), c = MakeFastSlam(4);
  const FilterState ea = Drive(&a, 1), eb = Drive(&b, 1), ec = Drive(&c, 1);
  EXPECT_EQ(ea.pose.pose.vector(), eb.pose.pose.vector());
  EXPECT_EQ(ea.pose.covariance, eb.pose.covariance);
  ASSERT_EQ(ea.landmarks.size(), eb.landmarks.size());
  for (size_t k = 0; k < ea.landmarks.size(); ++k) {
    EXPECT_EQ(ea.landmarks[k].position, eb.landmarks[k].position);
  }
  EXPECT_NE(ea.pose.pose.vector(), ec.pose.pose.vector());
}

TEST(FastSlam2Test, TracksTheRobotAndMapsThePosts) {
  FastSlam2 filter = MakeFastSlam(1);
  const FilterState estimate = Drive(&filter, 2);
  EXPECT_NEAR(estimate.pose.pose.x, 2.0, 0.02);
  EXPECT_NEAR(estimate.pose.pose.y, 0.0, 0.02);
  ASSERT_EQ(estimate.landmarks.size(), 3u);
  for (size_t k = 0; k < kPosts.size(); ++k) {
    EXPECT_LT((estimate.landmarks[k].position - kPosts[k]).norm(), 0.03) << k;
    EXPECT_GT(estimate.landmarks[k].covariance.determinant(), 0.0);
  }
  EXPECT_GE(*filter.effective_sample_size(), 1.0);
}

TEST(FastSlam2Test, EachParticleAssociatesWithItsOwnMap) {
  // The shared association swapped two posts 1 m apart: every particle pairs them back within
  // its gate, so neither post is pulled towards the other.
  FastSlam2 filter = MakeFastSlam(1);
  const FilterState estimate = Drive(&filter, 2, /*cross_matches=*/true);
  for (size_t k = 0; k < kPosts.size(); ++k) {
    EXPECT_LT((estimate.landmarks[k].position - kPosts[k]).norm(), 0.03) << k;
  }
  EXPECT_NEAR(estimate.pose.pose.x, 2.0, 0.02);
}

TEST(FastSlam2Test, ParticlesShareTheirMapsAfterResampling) {
  // 2,000 mapped landmarks, 100 particles, twenty scans that resample: the maps together hold
  // about one map's nodes plus the paths the scans wrote, not 100 maps.
  FastSlam2 filter = MakeFastSlam(6);
  for (int k = 0; k < 2000; ++k) {
    filter.AddLandmark(Observe({}, {5.0 + (k % 40), -20.0 + (k / 40)}, nullptr));
  }
  const size_t one_map = filter.distinct_map_nodes();
  Drive(&filter, 3);
  const size_t together = filter.distinct_map_nodes();
  EXPECT_LT(together, 100 * one_map / 10) << "one map " << one_map;
  EXPECT_LE(together, one_map + 100 * 20 * 3 * 4);
}

TEST(FastSlam2Test, RemovedLandmarksLeaveEveryParticle) {
  FastSlam2 filter = MakeFastSlam(1, 10);
  const int64_t a = filter.AddLandmark(Observe({}, {1.0, 0.0}, nullptr));
  const int64_t b = filter.AddLandmark(Observe({}, {2.0, 0.0}, nullptr));
  filter.RemoveLandmark(a);
  EXPECT_EQ(filter.landmark_count(), 1);
  EXPECT_TRUE(filter.LandmarksNearSensor(5.0) == std::vector<int64_t>{b});
  EXPECT_GT(filter.AddLandmark(Observe({}, {3.0, 0.0}, nullptr)), b);
}

}  // namespace
}  // namespace rsp::core
