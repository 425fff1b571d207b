// The revisit recogniser's cost per scan against map size (Google Benchmark): a map of N
// landmarks at Victoria Park's density (one tree per 75 m^2), its 80-m laser, six trees seen
// per scan, and every observation unexplained, so that every scan searches (the worst case: a
// real session searches only while the map grows doubles). Target: at most 2 ms per scan at
// 1,000 landmarks.
//   build/bench/revisit_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "core/filter/localization_filter.h"
#include "core/map/revisit_recognizer.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"

namespace rsp::core {
namespace {

constexpr double kRangeM = 80.0;
constexpr double kSquareMPerTree = 75.0;

void BM_RevisitSearchPerScan(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const double side = std::sqrt(n * kSquareMPerTree);
  Random random(3);
  std::vector<LandmarkEstimate> map;
  for (int k = 0; k < n; ++k) {
    LandmarkEstimate landmark;
    landmark.id = k + 1;
    landmark.position = {side * Uniform01(random), side * Uniform01(random)};
    landmark.covariance = Eigen::Matrix2d::Identity() * 0.01;
    landmark.status = LandmarkStatus::kConfirmed;
    landmark.sightings = 10;
    map.push_back(landmark);
  }
  const RangeBearingModel sensor(Pose2{});
  MotionModelOptions motion_options;
  LocalizationFilter filter({Pose2{side / 2, side / 2, 0.0}, Eigen::Matrix3d::Identity() * 1e-4},
                            MakeMotionModel(motion_options), MotionNoiseOptions{}, sensor,
                            kRangeM / 2);
  if (!filter.SeedLandmarks(map).ok()) state.SkipWithError("seeding the map failed");
  RevisitOptions options;
  options.enabled = true;
  options.search_radius_m = 2 * kRangeM;
  options.recent_s = 1e-9;  // Every landmark is old: all are candidates.
  RevisitRecognizer recognizer(options, sensor, 5);
  // The robot drives 0.3 m per scan across the middle, seeing the six nearest trees: the
  // window holds about 40 distinct ones. Scans precomputed, cycled.
  const auto motion = MakeMotionModel(motion_options);
  constexpr int kScans = 200;
  std::vector<std::vector<RangeBearing>> scans(kScans);
  std::vector<Association> associations(kScans);
  for (int s = 0; s < kScans; ++s) {
    const Eigen::Vector2d robot(side / 2 - 30 + 0.3 * s, side / 2);
    std::vector<std::pair<double, Eigen::Vector2d>> nearest;
    for (const auto& landmark : map) {
      const Eigen::Vector2d d = landmark.position - robot;
      nearest.emplace_back(d.norm(), d);
    }
    std::partial_sort(nearest.begin(), nearest.begin() + 6, nearest.end(),
                      [](const auto& a, const auto& b) { return a.first < b.first; });
    for (int k = 0; k < 6; ++k) {
      RangeBearing z;
      z.range = nearest[k].first;
      z.bearing = std::atan2(nearest[k].second.y(), nearest[k].second.x());
      scans[s].push_back(z);
      associations[s].unmatched.push_back(k);
    }
  }
  double time = 10.0;
  int s = 0;
  for (auto _ : state) {
    time += 0.1;
    recognizer.Move(*motion, {0.3, 0.0});
    benchmark::DoNotOptimize(recognizer.Observe(time, scans[s], associations[s], filter));
    s = (s + 1) % kScans;
  }
  state.counters["searches"] = static_cast<double>(recognizer.counts().searches);
  state.counters["landmarks"] = n;
}
BENCHMARK(BM_RevisitSearchPerScan)
    ->Arg(100)
    ->Arg(500)
    ->Arg(1000)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace rsp::core

BENCHMARK_MAIN();
