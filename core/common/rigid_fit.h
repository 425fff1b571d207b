#ifndef RSP_CORE_COMMON_RIGID_FIT_H_
#define RSP_CORE_COMMON_RIGID_FIT_H_

#include <Eigen/Core>
#include <vector>

#include "core/common/pose2.h"

namespace rsp::core {

// The rotation and translation (no scale) that best maps `from` onto `to` in least squares
// (Umeyama 1991, in 2-D): to ~ fit.TransformPoint(from). Needs two or more pairs.
Pose2 FitRigid2d(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to);

// The rotation about `origin` that best maps `from` onto `to` in least squares (closed form: atan2
// of the summed cross and dot products of the pairs about the origin), radians.
double FitRotationAbout(const Eigen::Vector2d& origin, const std::vector<Eigen::Vector2d>& from,
                        const std::vector<Eigen::Vector2d>& to);

// The same with a scale: to ~ fit.TransformPoint(scale * from). Needs two or more distinct
// points in `from`.
struct SimilarityFit {
  Pose2 rigid;
  double scale = 1.0;
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const { return rigid.TransformPoint(scale * p); }
};
SimilarityFit FitSimilarity2d(const std::vector<Eigen::Vector2d>& from,
                              const std::vector<Eigen::Vector2d>& to);

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_RIGID_FIT_H_
