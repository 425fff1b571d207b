#ifndef RSP_CORE_COMMON_LANDMARK_GRID_H_
#define RSP_CORE_COMMON_LANDMARK_GRID_H_

#include <Eigen/Core>
#include <cstdint>
#include <unordered_map>
#include <vector>

namespace rsp::core {

// A uniform hash grid over landmark positions, so that "which landmarks are near the sensor"
// costs what is near, not the map size (the particle filters' update must not grow with N).
class LandmarkGrid {
 public:
  explicit LandmarkGrid(double cell_size_m);
  double cell_size() const { return cell_size_; }

  // Inserts or moves a landmark.
  void Set(int64_t id, const Eigen::Vector2d& position);
  void Erase(int64_t id);

  // Ids within `radius` of `center`, in no particular order.
  std::vector<int64_t> Near(const Eigen::Vector2d& center, double radius) const;

 private:
  struct Entry {
    Eigen::Vector2d position;
    int64_t cell;
  };

  int64_t CellIndex(double coordinate) const;  // floor(coordinate / cell size), clamped.
  int64_t CellOf(const Eigen::Vector2d& position) const;
  static int64_t CellKey(int64_t ix, int64_t iy) {  // Unsigned: shifting a negative is UB.
    return static_cast<int64_t>((static_cast<uint64_t>(ix) << 32) ^
                                (static_cast<uint64_t>(iy) & 0xffffffffu));
  }

  double cell_size_;
  std::unordered_map<int64_t, std::vector<int64_t>> cells_;
  std::unordered_map<int64_t, Entry> entries_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_LANDMARK_GRID_H_
