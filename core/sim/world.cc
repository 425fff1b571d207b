#include "core/sim/world.h"

#include <algorithm>
#include <cmath>

namespace rsp::core {

double CastRay(const World& world, const Eigen::Vector2d& origin, const Eigen::Vector2d& direction,
               double max_range, bool* hit_cylinder) {
  double nearest = max_range;
  for (const auto& cylinder : world.cylinders) {
    // |origin + t d - c|^2 = r^2 with |d| = 1: t^2 + 2 b t + c0 = 0.
    const Eigen::Vector2d offset = origin - cylinder.center;
    const double b = offset.dot(direction);
    const double c0 = offset.squaredNorm() - cylinder.radius * cylinder.radius;
    const double discriminant = b * b - c0;
    if (discriminant < 0.0) continue;
    const double t = -b - std::sqrt(discriminant);
    if (t > 0.0) nearest = std::min(nearest, t);
  }
  const double nearest_cylinder = nearest;
  for (const auto& wall : world.walls) {
    const Eigen::Vector2d edge = wall.b - wall.a;
    const double denominator = direction.x() * edge.y() - direction.y() * edge.x();
    if (std::abs(denominator) < 1e-12) continue;
    const Eigen::Vector2d to_a = wall.a - origin;
    const double t = (to_a.x() * edge.y() - to_a.y() * edge.x()) / denominator;
    const double s = (to_a.x() * direction.y() - to_a.y() * direction.x()) / denominator;
    if (t > 0.0 && s >= 0.0 && s <= 1.0) nearest = std::min(nearest, t);
  }
  if (hit_cylinder) *hit_cylinder = nearest < max_range && nearest == nearest_cylinder;
  return nearest;
}

}  // namespace rsp::core
