#include "core/common/landmark_grid.h"

#include <algorithm>
#include <cmath>

namespace rsp::core {

LandmarkGrid::LandmarkGrid(double cell_size_m) : cell_size_(cell_size_m) {}

int64_t LandmarkGrid::CellIndex(double coordinate) const {
  // Clamped: a diverged (huge or NaN) position must not make the cast undefined; it lands in
  // an edge cell, where it is still found by its own coordinates.
  constexpr double kLimit = 1099511627776.0;  // 2^40 cells.
  const double cell = std::floor(coordinate / cell_size_);
  if (!(cell > -kLimit)) return -static_cast<int64_t>(kLimit);
  if (!(cell < kLimit)) return static_cast<int64_t>(kLimit);
  return static_cast<int64_t>(cell);
}

int64_t LandmarkGrid::CellOf(const Eigen::Vector2d& position) const {
  return CellKey(CellIndex(position.x()), CellIndex(position.y()));
}

void LandmarkGrid::Set(int64_t id, const Eigen::Vector2d& position) {
  const int64_t cell = CellOf(position);
  auto [it, inserted] = entries_.try_emplace(id, Entry{position, cell});
  if (!inserted) {
    if (it->second.cell != cell) {
      auto& old_cell = cells_[it->second.cell];
      old_cell.erase(std::find(old_cell.begin(), old_cell.end(), id));
      if (old_cell.empty()) cells_.erase(it->second.cell);
      cells_[cell].push_back(id);
    }
    it->second = {position, cell};
    return;
  }
  cells_[cell].push_back(id);
}

void LandmarkGrid::Erase(int64_t id) {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return;
  auto& cell = cells_[it->second.cell];
  cell.erase(std::find(cell.begin(), cell.end(), id));
  if (cell.empty()) cells_.erase(it->second.cell);
  entries_.erase(it);
}

std::vector<int64_t> LandmarkGrid::Near(const Eigen::Vector2d& center, double radius) const {
  std::vector<int64_t> near;
  const double radius2 = radius * radius;
  const auto index = [this](double v) { return CellIndex(v); };
  for (int64_t ix = index(center.x() - radius); ix <= index(center.x() + radius); ++ix) {
    for (int64_t iy = index(center.y() - radius); iy <= index(center.y() + radius); ++iy) {
      const auto cell = cells_.find(CellKey(ix, iy));
      if (cell == cells_.end()) continue;
      for (const int64_t id : cell->second) {
        if ((entries_.at(id).position - center).squaredNorm() <= radius2) near.push_back(id);
      }
    }
  }
  std::sort(near.begin(), near.end());  // Hash order must not reach the association.
  return near;
}

}  // namespace rsp::core
