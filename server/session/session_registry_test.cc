#include "server/session/session_registry.h"

#include <gtest/gtest.h>

#include "core/testing/valid_options.h"

namespace rsp::server {
namespace {

using rsp::testing::Valid;

core::PoseEstimate Start() { return {{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-6}; }

// A config reaches the registry only as ValidPipelineOptions, so an oversized one is refused
// where it enters, before anything is allocated.
TEST(SessionRegistryTest, OversizedConfigsNeverBecomeValidOptions) {
  core::PipelineOptions options;
  options.algorithm = core::Algorithm::kMpf;
  options.particles.pose_particles = 20000000;  // Took 14 s and 630 MiB before it was bounded.
  core::ValidPipelineOptions valid;
  const core::Status status = core::ValidPipelineOptions::Make(options, &valid);
  EXPECT_EQ(status.code(), core::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("particles.pose_particles must be in [1, 100000]"),
            std::string::npos)
      << status.message();
  EXPECT_EQ(valid->particles.pose_particles, core::ParticleOptions{}.pose_particles);
  EXPECT_TRUE(core::PipelineOptions{}.Validate().ok()) << "ValidPipelineOptions() holds them";
}

TEST(SessionRegistryTest, AMapCapOverTheServersIsRefused) {
  RegistryLimits limits;
  limits.max_landmarks = 500;
  SessionRegistry registry(limits);
  core::PipelineOptions options;
  options.maintenance.max_landmarks = 501;
  std::shared_ptr<Session> session;
  const core::Status status = registry.Create("big-map", Valid(options), Start(), &session);
  EXPECT_EQ(status.code(), core::StatusCode::kResourceExhausted);  // A quota.
  EXPECT_NE(status.message().find("over this server's maximum of 500"), std::string::npos)
      << status.message();
  options.maintenance.max_landmarks = 500;
  EXPECT_TRUE(registry.Create("big-map", Valid(options), Start(), &session).ok());
}

// A stopping server's sessions are gone from it but not deleted: closed() lets its calls say
// UNAVAILABLE (server/api/service_context.cc NoSession), which a reconnecting watcher retries.
TEST(SessionRegistryTest, ClosingAllIsSeenAsStoppingNotAsDeletion) {
  SessionRegistry registry{RegistryLimits{}};
  std::shared_ptr<Session> session;
  ASSERT_TRUE(registry.Create("s", Valid(core::PipelineOptions{}), Start(), &session).ok());
  EXPECT_FALSE(registry.closed());
  registry.CloseAll();
  EXPECT_TRUE(registry.closed());
  EXPECT_EQ(registry.Find("s"), nullptr);
}

TEST(SessionRegistryTest, TheMemoryBudgetRefusesWhatWouldNotFitAndIsGivenBackOnDelete) {
  core::PipelineOptions ekf;  // 1000 landmarks: the covariance alone is about 100 MiB.
  RegistryLimits limits;
  const size_t one = Session::EstimateMemoryBytes(ekf, limits.session);
  EXPECT_GT(one, size_t{8} * 2003 * 2003);
  limits.max_memory_bytes = one + one / 2;  // Room for one such session, not two.
  SessionRegistry registry(limits);
  std::shared_ptr<Session> first, second;
  ASSERT_TRUE(registry.Create("first", Valid(ekf), Start(), &first).ok());
  EXPECT_EQ(registry.reserved_memory_bytes(), one);
  const core::Status refused = registry.Create("second", Valid(ekf), Start(), &second);
  EXPECT_EQ(refused.code(), core::StatusCode::kResourceExhausted);
  EXPECT_NE(refused.message().find("memory budget"), std::string::npos) << refused.message();
  EXPECT_EQ(registry.Find("second"), nullptr);
  // A smaller map fits in what is left.
  core::PipelineOptions small = ekf;
  small.maintenance.max_landmarks = 100;
  ASSERT_TRUE(registry.Create("small", Valid(small), Start(), &second).ok());
  ASSERT_TRUE(registry.Delete("first").ok());
  ASSERT_TRUE(registry.Delete("small").ok());
  EXPECT_EQ(registry.reserved_memory_bytes(), 0u);
  EXPECT_TRUE(registry.Create("second", Valid(ekf), Start(), &second).ok());
}

TEST(SessionRegistryTest, PeakEstimatesGrowWithWhatTheyDependOn) {
  core::PipelineOptions options;
  const size_t ekf = core::EstimatePeakMemoryBytes(options);
  options.maintenance.max_landmarks = 2000;
  EXPECT_GT(core::EstimatePeakMemoryBytes(options), 3.5 * ekf);  // Quadratic in the map.
  options.algorithm = core::Algorithm::kFastSlam2;
  const size_t fastslam = core::EstimatePeakMemoryBytes(options);
  options.particles.pose_particles *= 10;
  EXPECT_GT(core::EstimatePeakMemoryBytes(options), 5 * fastslam);  // Linear in the particles.
}

}  // namespace
}  // namespace rsp::server
