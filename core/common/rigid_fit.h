#ifndef RSP_CORE_COMMON_RIGID_FIT_H_
#define RSP_CORE_COMMON_RIGID_FIT_H_

#include <Eigen/Core>
#include <vector>

#include "core/common/pose2.h"

namespace rsp::core {

// The rotation and translation (no scale) that best maps `from` onto `to` in least squares
// (Umeyama 1991, in 2-D): to ~ fit.TransformPoint(from). Needs two or more pairs.
Pose2 FitRigid2d(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to);

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_RIGID_FIT_H_
