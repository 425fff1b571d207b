// What MPF and FastSLAM 2.0 share, tested once for both: seeded determinism, tracking and
// mapping on a short drive, a weighted-mean estimate, landmark removal without id reuse.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include "core/filter/fastslam2.h"
#include "core/filter/mpf_slam.h"
#include "core/motion/motion_models.h"
#include "core/testing/particle_filter_testing.h"

namespace rsp::core {
namespace {

using testing::FilterState;
using testing::kPosts;
using testing::kSensor;
using testing::Observe;

const PoseEstimate kStart{{}, Eigen::Matrix3d::Identity() * 1e-6};

ParticleOptions Seeded(uint64_t seed) {
  ParticleOptions options;
  options.seed = seed;
  return options;
}

// Each filter with the drive its own tests use.
struct Mpf {
  using Filter = MpfSlam;
  static MpfSlam Make(uint64_t seed) {
    return MpfSlam(kStart, std::make_shared<OdometryModel>(), MotionNoiseOptions{}, kSensor,
                   Seeded(seed), 2.0);
  }
  static FilterState Drive(MpfSlam* filter, uint64_t noise_seed) {
    return testing::Drive(filter, noise_seed, 1, 0.5);
  }
};
struct FastSlam {
  using Filter = FastSlam2;
  static FastSlam2 Make(uint64_t seed) {
    return FastSlam2(kStart, std::make_shared<OdometryModel>(), MotionNoiseOptions{}, kSensor,
                     Seeded(seed), 9.21, 2.0);
  }
  static FilterState Drive(FastSlam2* filter, uint64_t noise_seed) {
    return testing::Drive(filter, noise_seed, 10, 0.1);
  }
};

template <typename Traits>
class ParticleFilterTest : public ::testing::Test {};
using ParticleFilters = ::testing::Types<Mpf, FastSlam>;
TYPED_TEST_SUITE(ParticleFilterTest, ParticleFilters, );  // Empty: clang -Wpedantic.

TYPED_TEST(ParticleFilterTest, SameSeedSameInputGivesBitIdenticalOutput) {
  auto a = TypeParam::Make(3), b = TypeParam::Make(3), c = TypeParam::Make(4);
  const FilterState ea = TypeParam::Drive(&a, 1), eb = TypeParam::Drive(&b, 1),
                    ec = TypeParam::Drive(&c, 1);
  EXPECT_EQ(ea.pose.pose.vector(), eb.pose.pose.vector());
  EXPECT_EQ(ea.pose.covariance, eb.pose.covariance);
  ASSERT_EQ(ea.landmarks.size(), eb.landmarks.size());
  for (size_t k = 0; k < ea.landmarks.size(); ++k) {
    EXPECT_EQ(ea.landmarks[k].position, eb.landmarks[k].position);
    EXPECT_EQ(ea.landmarks[k].covariance, eb.landmarks[k].covariance);
  }
  EXPECT_NE(ea.pose.pose.vector(), ec.pose.pose.vector());
}

TYPED_TEST(ParticleFilterTest, TracksTheRobotAndMapsThePosts) {
  auto filter = TypeParam::Make(1);
  const FilterState estimate = TypeParam::Drive(&filter, 2);
  EXPECT_NEAR(estimate.pose.pose.x, 2.0, 0.02);
  EXPECT_NEAR(estimate.pose.pose.y, 0.0, 0.02);
  ASSERT_EQ(estimate.landmarks.size(), kPosts.size());
  for (size_t k = 0; k < kPosts.size(); ++k) {
    EXPECT_LT((estimate.landmarks[k].position - kPosts[k]).norm(), 0.03) << k;
    EXPECT_GT(estimate.landmarks[k].covariance.determinant(), 0.0);
  }
  const double ess = *filter.effective_sample_size();
  EXPECT_GE(ess, 1.0);
  EXPECT_LE(ess, 100.0 + 1e-9);
}

TYPED_TEST(ParticleFilterTest, RemovedLandmarksAreForgottenAndIdsNotReused) {
  auto filter = TypeParam::Make(1);
  const int64_t a = filter.AddLandmark(Observe({}, {1.0, 0.0}, nullptr));
  const int64_t b = filter.AddLandmark(Observe({}, {2.0, 0.0}, nullptr));
  filter.RemoveLandmark(a);
  EXPECT_EQ(filter.landmark_count(), 1);
  EXPECT_TRUE(filter.LandmarksNearSensor(5.0) == std::vector<int64_t>{b});
  EXPECT_FALSE(filter.landmark(a).has_value());
  EXPECT_GT(filter.AddLandmark(Observe({}, {3.0, 0.0}, nullptr)), b);
}

}  // namespace
}  // namespace rsp::core
