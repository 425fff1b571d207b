#include "core/common/rigid_fit.h"

#include <cmath>

namespace rsp::core {

namespace {

SimilarityFit Fit(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to,
                  bool with_scale) {
  Eigen::Vector2d mean_from = Eigen::Vector2d::Zero(), mean_to = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < from.size(); ++i) {
    mean_from += from[i];
    mean_to += to[i];
  }
  mean_from /= static_cast<double>(from.size());
  mean_to /= static_cast<double>(to.size());
  // In 2-D the optimal rotation is atan2 of the summed cross and dot products of the centred
  // pairs, and the optimal scale their norm over the spread of `from` (Umeyama's, in 2-D).
  double cross = 0.0, dot = 0.0, spread = 0.0;
  for (size_t i = 0; i < from.size(); ++i) {
    const Eigen::Vector2d a = from[i] - mean_from, b = to[i] - mean_to;
    cross += a.x() * b.y() - a.y() * b.x();
    dot += a.dot(b);
    spread += a.squaredNorm();
  }
  SimilarityFit fit;
  if (with_scale && spread > 0.0) fit.scale = std::hypot(cross, dot) / spread;
  const double theta = std::atan2(cross, dot);
  const Pose2 rotation{0.0, 0.0, theta};
  const Eigen::Vector2d t = mean_to - rotation.TransformPoint(fit.scale * mean_from);
  fit.rigid = {t.x(), t.y(), theta};
  return fit;
}

}  // namespace

Pose2 FitRigid2d(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to) {
  return Fit(from, to, false).rigid;
}

double FitRotationAbout(const Eigen::Vector2d& origin, const std::vector<Eigen::Vector2d>& from,
                        const std::vector<Eigen::Vector2d>& to) {
  double cross = 0.0, dot = 0.0;
  for (size_t i = 0; i < from.size(); ++i) {
    const Eigen::Vector2d a = from[i] - origin, b = to[i] - origin;
    cross += a.x() * b.y() - a.y() * b.x();
    dot += a.dot(b);
  }
  return std::atan2(cross, dot);
}

SimilarityFit FitSimilarity2d(const std::vector<Eigen::Vector2d>& from,
                              const std::vector<Eigen::Vector2d>& to) {
  return Fit(from, to, true);
}

}  // namespace rsp::core
