// The SlamFilter contract, checked on every filter: preconditions as Status, the change set a
// session publishes from, single-landmark reads.
#include "core/filter/slam_filter.h"

#include <gtest/gtest.h>

#include <memory>

#include "core/filter/ekf_slam.h"
#include "core/filter/fastslam2.h"
#include "core/filter/mpf_slam.h"
#include "core/motion/motion_models.h"
#include "core/smoother/smoother_slam.h"
#include "core/testing/particle_filter_testing.h"

namespace rsp::core {
namespace {

using testing::kSensor;
using testing::Observe;

const PoseEstimate kStart{{}, Eigen::Matrix3d::Identity() * 1e-6};

struct Ekf {
  static constexpr bool kRevises = false;
  static std::unique_ptr<SlamFilter> Make() {
    return std::make_unique<EkfSlam>(kStart, std::make_shared<OdometryModel>(),
                                     MotionNoiseOptions{}, kSensor);
  }
};
struct Mpf {
  static constexpr bool kRevises = false;
  static std::unique_ptr<SlamFilter> Make() {
    return std::make_unique<MpfSlam>(kStart, std::make_shared<OdometryModel>(),
                                     MotionNoiseOptions{}, kSensor, ParticleOptions{}, 2.0);
  }
};
struct FastSlam {
  static constexpr bool kRevises = false;
  static std::unique_ptr<SlamFilter> Make() {
    return std::make_unique<FastSlam2>(kStart, std::make_shared<OdometryModel>(),
                                       MotionNoiseOptions{}, kSensor, ParticleOptions{}, 9.21, 2.0);
  }
};

struct Smoother {
  static constexpr bool kRevises = true;  // Every solve revises its window's keyframes.
  static std::unique_ptr<SlamFilter> Make() {
    return std::make_unique<SmootherSlam>(kStart, std::make_shared<OdometryModel>(),
                                          MotionNoiseOptions{}, kSensor, SmootherOptions{}, 2.0);
  }
};

template <typename Factory>
class SlamFilterContractTest : public ::testing::Test {};
using Filters = ::testing::Types<Ekf, Mpf, FastSlam, Smoother>;
TYPED_TEST_SUITE(SlamFilterContractTest, Filters, );  // Empty: clang -Wpedantic.

TYPED_TEST(SlamFilterContractTest, AMatchNamingNoLandmarkIsRejectedAndChangesNothing) {
  auto filter = TypeParam::Make();
  const Eigen::Vector2d post(1.0, 0.5);
  const int64_t id = filter->AddLandmark(Observe({}, post, nullptr));
  filter->Predict({0.1, 0.0}, 0.1);
  const PoseEstimate before = filter->pose();
  const std::vector<RangeBearing> observations = {Observe({0.1, 0.0, 0.0}, post, nullptr)};
  Status status = filter->Update(observations, {{0, id + 100, 0.0}});
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("not mapped"), std::string::npos) << status.message();
  status = filter->Update(observations, {{3, id, 0.0}});
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(filter->pose().pose.vector(), before.pose.vector());
  EXPECT_EQ(filter->pose().covariance, before.covariance);
  EXPECT_TRUE(filter->Update(observations, {{0, id, 0.0}}).ok());
}

TYPED_TEST(SlamFilterContractTest, ChangesNameWhatWasAddedUpdatedAndRemoved) {
  auto filter = TypeParam::Make();
  const Eigen::Vector2d a(1.0, 0.5), b(1.5, -0.5), c(2.0, 1.0);
  const int64_t id_a = filter->AddLandmark(Observe({}, a, nullptr));
  const int64_t id_b = filter->AddLandmark(Observe({}, b, nullptr));
  LandmarkChanges changes = filter->TakeLandmarkChanges();
  EXPECT_FALSE(changes.all);
  EXPECT_EQ(changes.changed, (std::vector<int64_t>{id_a, id_b}));
  EXPECT_TRUE(filter->TakeLandmarkChanges().empty());  // Taken: cleared.

  filter->Predict({0.1, 0.0}, 0.1);  // Motion alone moves no landmark.
  EXPECT_TRUE(filter->TakeLandmarkChanges().empty());

  const Pose2 robot{0.1, 0.0, 0.0};
  ASSERT_TRUE(filter->Update({Observe(robot, a, nullptr)}, {{0, id_a, 0.0}}).ok());
  changes = filter->TakeLandmarkChanges();
  // The EKF's update moves every correlated landmark; a particle filter's only the matched one;
  // the smoother's those its window solved (here both, seen from the same keyframe).
  EXPECT_TRUE(changes.all || changes.changed == std::vector<int64_t>{id_a} ||
              (TypeParam::kRevises && changes.changed == std::vector<int64_t>{id_a, id_b}));

  const int64_t id_c = filter->AddLandmark(Observe(robot, c, nullptr));
  filter->RemoveLandmark(id_b);
  changes = filter->TakeLandmarkChanges();
  EXPECT_EQ(changes.changed, std::vector<int64_t>{id_c});
  EXPECT_EQ(changes.removed, std::vector<int64_t>{id_b});
  EXPECT_FALSE(filter->landmark(id_b).has_value());

  for (const LandmarkEstimate& landmark : filter->landmarks()) {
    const auto one = filter->landmark(landmark.id);
    ASSERT_TRUE(one.has_value());
    EXPECT_EQ(one->position, landmark.position);
    EXPECT_EQ(one->covariance, landmark.covariance);
    EXPECT_EQ(one->sightings, landmark.sightings);
  }
  EXPECT_EQ(filter->robot_count(), 1);
  EXPECT_EQ(filter->TakeTrajectoryRevision().has_value(), TypeParam::kRevises);
  EXPECT_FALSE(filter->TakeTrajectoryRevision().has_value());  // Taken: cleared.
}

}  // namespace
}  // namespace rsp::core
