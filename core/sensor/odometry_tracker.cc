#include "core/sensor/odometry_tracker.h"

#include <cmath>
#include <string>

namespace rsp::core {

Increment OdometryTracker::Between(const Pose2& from, const Pose2& to) {
  const double dx = to.x - from.x, dy = to.y - from.y;
  const double forward = dx * std::cos(from.theta) + dy * std::sin(from.theta);
  const double distance = std::copysign(std::hypot(dx, dy), forward);
  return {distance, WrapAngle(to.theta - from.theta)};
}

Status OdometryTracker::Add(const OdometryPose& odometry, std::optional<Increment>* increment) {
  increment->reset();
  if (!std::isfinite(odometry.time) || !odometry.pose.IsFinite()) {
    return Status::InvalidArgument("odometry pose or time is not finite");
  }
  if (last_ && odometry.time <= last_->time) {
    return Status::FailedPrecondition("odometry time " + std::to_string(odometry.time) +
                                      " does not advance past " + std::to_string(last_->time));
  }
  if (last_) *increment = Between(last_->pose, odometry.pose);
  last_ = odometry;
  return Status::Ok();
}

}  // namespace rsp::core
