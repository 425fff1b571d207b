#include "core/common/landmark_grid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>

namespace rsp::core {
namespace {

TEST(LandmarkGridTest, NearEqualsABruteForceSearchAfterMovesAndErasures) {
  LandmarkGrid grid(2.0);
  std::map<int64_t, Eigen::Vector2d> reference;
  std::mt19937_64 random(11);
  std::uniform_real_distribution<double> coordinate(-30.0, 30.0);
  for (int64_t id = 1; id <= 2000; ++id) {
    reference[id] = {coordinate(random), coordinate(random)};
    grid.Set(id, reference[id]);
  }
  for (int64_t id = 1; id <= 2000; id += 3) {  // Moves, across cells.
    reference[id] = {coordinate(random), coordinate(random)};
    grid.Set(id, reference[id]);
  }
  for (int64_t id = 2; id <= 2000; id += 7) {
    reference.erase(id);
    grid.Erase(id);
  }
  for (int query = 0; query < 200; ++query) {
    const Eigen::Vector2d center(coordinate(random), coordinate(random));
    const double radius = 0.5 + query % 10;
    std::vector<int64_t> expected;
    for (const auto& [id, p] : reference) {
      if ((p - center).norm() <= radius) expected.push_back(id);
    }
    EXPECT_EQ(grid.Near(center, radius), expected);
  }
}

}  // namespace
}  // namespace rsp::core
