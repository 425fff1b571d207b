#ifndef RSP_CORE_SIM_WORLD_H_
#define RSP_CORE_SIM_WORLD_H_

#include <Eigen/Core>
#include <vector>

namespace rsp::core {

struct Cylinder {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0.05;
};

struct Wall {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
};

// The ground-truth environment: cylindrical landmarks and (optional) walls that a laser hits
// but that are not landmarks.
struct World {
  std::vector<Cylinder> cylinders;
  std::vector<Wall> walls;
};

// Distance along the unit ray origin + t * direction to the first surface, or max_range;
// `hit_cylinder` (optional) says whether that surface is a cylinder's.
double CastRay(const World& world, const Eigen::Vector2d& origin, const Eigen::Vector2d& direction,
               double max_range, bool* hit_cylinder = nullptr);

}  // namespace rsp::core

#endif  // RSP_CORE_SIM_WORLD_H_
