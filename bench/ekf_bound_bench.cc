// How close the EKF update is to the machine's limit. A full EKF update must touch the whole
// (3+2N)^2 covariance once per scan when the scan's k observations are batched: a symmetric
// rank-2k update. This bench measures, in one run and one thread: memory bandwidth (a triad
// over arrays larger than the caches), that bound (Eigen's rank-2k update of the lower triangle
// of a random P), and EkfSlam::Update with k matched observations at the same N; then prints
// the update's ratio to the bound.
//
//   ekf_bound_bench [--sizes 1000,2000,3000] [--observations 10] [--repeats 5]
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "core/filter/ekf_slam.h"
#include "core/motion/motion_models.h"
#include "core/observation/range_bearing_model.h"

namespace {

using namespace rsp::core;
using Clock = std::chrono::steady_clock;

template <typename F>
double BestMs(int repeats, F&& f) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto start = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - start).count());
  }
  return best;
}

double TriadGBs() {
  const size_t n = size_t{1} << 24;  // 3 x 128 MB.
  Eigen::VectorXd a = Eigen::VectorXd::Zero(n), b = Eigen::VectorXd::Random(n),
                  c = Eigen::VectorXd::Random(n);
  const double ms = BestMs(5, [&] { a.noalias() = b + 3.0 * c; });
  return 3.0 * n * sizeof(double) / (ms * 1e6);
}

double BoundMs(int n, int rank, int repeats) {
  Eigen::MatrixXd P = Eigen::MatrixXd::Random(n, n);
  const Eigen::MatrixXd W = Eigen::MatrixXd::Random(n, rank) * 1e-3;
  return BestMs(repeats, [&] { P.selfadjointView<Eigen::Lower>().rankUpdate(W, -1.0); });
}

double EkfUpdateMs(int landmarks, int observations, int repeats) {
  const RangeBearingModel sensor;
  EkfSlam ekf({{}, Eigen::Matrix3d::Identity() * 1e-4}, std::make_shared<OdometryModel>(),
              MotionNoiseOptions{}, sensor);
  std::mt19937_64 random(3);
  std::uniform_real_distribution<double> coordinate(-50.0, 50.0);
  std::vector<int64_t> ids;
  std::vector<Eigen::Vector2d> positions;
  auto observe = [&](const Eigen::Vector2d& p) {
    const Eigen::Vector2d z = sensor.Predict(ekf.pose().pose, p, nullptr, nullptr);
    RangeBearing observation;
    observation.range = z.x();
    observation.bearing = z.y();
    observation.covariance = Eigen::Vector2d(1e-4, 1e-4).asDiagonal();
    return observation;
  };
  for (int k = 0; k < landmarks; ++k) {
    positions.emplace_back(coordinate(random), coordinate(random));
    ids.push_back(ekf.AddLandmark(observe(positions.back())));
  }
  std::vector<RangeBearing> z;
  std::vector<Match> matches;
  for (int j = 0; j < observations; ++j) {
    const int k = static_cast<int>(random() % landmarks);
    z.push_back(observe(positions[k] + Eigen::Vector2d(0.01, -0.01)));
    matches.push_back({j, ids[k], 0.0});
  }
  return BestMs(repeats, [&] { ekf.Update(z, matches); });
}

}  // namespace

int main(int argc, char** argv) {
  std::string sizes = "1000,2000,3000";
  int observations = 10, repeats = 5;
  CLI::App app("The EKF update against the bound of one pass over P's lower triangle.",
               "ekf_bound_bench");
  app.add_option("--sizes", sizes, "comma-separated N")->capture_default_str();
  app.add_option("--observations", observations, "observations per update")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--repeats", repeats, "best of this many")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  std::printf("triad bandwidth: %.1f GB/s (one thread)\n", TriadGBs());
  std::printf("%6s %6s %10s %14s %14s %8s\n", "N", "k", "P_MB", "bound_ms", "ekf_update_ms",
              "ratio");
  std::stringstream list(sizes);
  for (std::string item; std::getline(list, item, ',');) {
    const int landmarks = std::stoi(item);
    const int n = 3 + 2 * landmarks;
    const double bound = BoundMs(n, 2 * observations, repeats);
    const double update = EkfUpdateMs(landmarks, observations, repeats);
    std::printf("%6d %6d %10.1f %14.3f %14.3f %8.2f\n", landmarks, observations,
                n * double(n) * 8 / 1e6, bound, update, update / bound);
    std::fflush(stdout);
  }
  return 0;
}
