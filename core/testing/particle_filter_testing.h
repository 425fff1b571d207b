#ifndef RSP_CORE_TESTING_PARTICLE_FILTER_TESTING_H_
#define RSP_CORE_TESTING_PARTICLE_FILTER_TESTING_H_

// Shared by the MPF and FastSLAM 2.0 unit tests: the sensor and a noisy observation of a post.
#include <Eigen/Core>
#include <vector>

#include "core/filter/random.h"
#include "core/filter/slam_filter.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::testing {

using core::LandmarkEstimate;
using core::Match;
using core::Pose2;
using core::PoseEstimate;
using core::Random;
using core::RangeBearing;
using core::RangeBearingModel;
using core::SampleGaussian;
using core::SlamFilter;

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

// The three posts the drives pass.
inline const std::vector<Eigen::Vector2d> kPosts = {{1.0, 1.0}, {2.0, -1.0}, {3.0, 0.8}};

// Drives 2 m along x past kPosts, observing each every 0.1 m, each 0.1 m predicted in `ticks`
// steps over `step_seconds`. With cross_matches the shared association swaps the first two
// posts (a wrong global hypothesis). Returns the final state.
inline FilterState Drive(SlamFilter* filter, uint64_t noise_seed, int ticks, double step_seconds,
                         bool cross_matches = false) {
  Random noise(noise_seed);
  Pose2 truth;
  std::vector<int64_t> ids;
  for (const auto& post : kPosts) ids.push_back(filter->AddLandmark(Observe(truth, post, &noise)));
  for (int step = 0; step < 20; ++step) {
    for (int tick = 0; tick < ticks; ++tick) {
      filter->Predict({0.1 / ticks, 0.0}, step_seconds / ticks);
    }
    truth.x += 0.1;
    std::vector<RangeBearing> observations;
    std::vector<Match> matches;
    for (size_t j = 0; j < kPosts.size(); ++j) {
      observations.push_back(Observe(truth, kPosts[j], &noise));
      const size_t landmark = cross_matches && j < 2 ? 1 - j : j;
      matches.push_back({static_cast<int>(j), ids[landmark], 0.0});
    }
    filter->Update(observations, matches);
  }
  return {filter->pose(), filter->landmarks()};
}

}  // namespace rsp::testing

#endif  // RSP_CORE_TESTING_PARTICLE_FILTER_TESTING_H_
