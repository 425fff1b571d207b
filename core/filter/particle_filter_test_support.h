#ifndef RSP_CORE_FILTER_PARTICLE_FILTER_TEST_SUPPORT_H_
#define RSP_CORE_FILTER_PARTICLE_FILTER_TEST_SUPPORT_H_

// Shared by the MPF and FastSLAM 2.0 unit tests: the sensor and a noisy observation of a post.
#include <Eigen/Core>
#include <vector>

#include "core/filter/random.h"
#include "core/filter/slam_filter.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::core::testing {

struct FilterState {
  PoseEstimate pose;
  std::vector<LandmarkEstimate> landmarks;
};

inline const RangeBearingModel kSensor({0.1, 0.0, 0.0});

// The observation of `landmark` from `robot` with 1 cm / 10 mrad noise (none if `noise` is null).
inline RangeBearing Observe(const Pose2& robot, const Eigen::Vector2d& landmark, Random* noise) {
  const Eigen::Vector2d z = kSensor.Predict(robot, landmark, nullptr, nullptr);
  RangeBearing observation;
  observation.covariance = Eigen::Vector2d(1e-4, 1e-4).asDiagonal();
  const Eigen::Vector2d n =
      noise ? SampleGaussian(observation.covariance, *noise) : Eigen::Vector2d::Zero();
  observation.range = z.x() + n.x();
  observation.bearing = z.y() + n.y();
  return observation;
}

}  // namespace rsp::core::testing

#endif  // RSP_CORE_FILTER_PARTICLE_FILTER_TEST_SUPPORT_H_
