#ifndef RSP_CORE_SENSOR_ODOMETRY_TRACKER_H_
#define RSP_CORE_SENSOR_ODOMETRY_TRACKER_H_

#include <optional>

#include "core/common/status.h"
#include "core/motion/motion_model.h"
#include "core/sensor/measurements.h"

namespace rsp::core {

// Sensor observation stage, odometry side: turns successive odometric poses (Player position2d)
// into the increments (d, dtheta) between them. d is signed: negative when driving backwards.
class OdometryTracker {
 public:
  // Returns the increment since the previous pose, or nothing for the first pose. Rejects
  // non-finite poses (INVALID_ARGUMENT) and times that do not advance (FAILED_PRECONDITION);
  // a rejected pose leaves the tracker unchanged.
  Status Add(const OdometryPose& odometry, std::optional<Increment>* increment);

  // Increment between two odometric poses: the motion expressed in the first pose's frame.
  static Increment Between(const Pose2& from, const Pose2& to);

  const std::optional<OdometryPose>& last() const { return last_; }
  // The last pose back after a snapshot.
  void Restore(const std::optional<OdometryPose>& last) { last_ = last; }

 private:
  std::optional<OdometryPose> last_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SENSOR_ODOMETRY_TRACKER_H_
