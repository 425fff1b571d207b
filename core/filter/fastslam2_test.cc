#include "core/filter/fastslam2.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "core/motion/motion_models.h"
#include "core/testing/particle_filter_testing.h"

namespace rsp::core {
namespace {

using testing::FilterState;
using testing::kSensor;
using testing::Observe;

FastSlam2 MakeFastSlam(uint64_t seed, int particles = 100, ParticleOptions options = {}) {
  options.seed = seed;
  options.pose_particles = particles;
  return FastSlam2({{}, Eigen::Matrix3d::Identity() * 1e-6}, std::make_shared<OdometryModel>(),
                   MotionNoiseOptions{}, kSensor, options, 9.21, 2.0);
}

using testing::kPosts;

// FastSLAM's drive: ten 10 ms predictions per 0.1 m.
FilterState Drive(FastSlam2* filter, uint64_t noise_seed, bool cross_matches = false) {
  return testing::Drive(filter, noise_seed, 10, 0.1, cross_matches);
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

TEST(FastSlam2Test, ATimeBudgetBoundsTheParticles) {
  // As the MPF's: an unmeetable budget leaves min_pose_particles, and a snapshot keeps them.
  ParticleOptions options;
  options.max_scan_ms = 1e-9;
  options.min_pose_particles = 15;
  FastSlam2 filter = MakeFastSlam(3, 100, options);
  const FilterState estimate = Drive(&filter, 2);
  EXPECT_EQ(*filter.pose_particle_count(), 15);
  EXPECT_NEAR(estimate.pose.pose.x, 2.0, 0.05);
  StateWriter out;
  ASSERT_TRUE(filter.SaveState(&out));
  FastSlam2 loaded = MakeFastSlam(3, 100, options);
  StateReader in(out.bytes());
  ASSERT_TRUE(loaded.LoadState(&in).ok());
  EXPECT_EQ(*loaded.pose_particle_count(), 15);
  EXPECT_EQ(loaded.pose().pose.vector(), filter.pose().pose.vector());
}

}  // namespace
}  // namespace rsp::core
