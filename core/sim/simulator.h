#ifndef RSP_CORE_SIM_SIMULATOR_H_
#define RSP_CORE_SIM_SIMULATOR_H_

#include <cstdint>
#include <optional>
#include <random>

#include "core/common/status.h"
#include "core/sensor/measurements.h"
#include "core/sim/scenario.h"

namespace rsp::core {

// A Pioneer-like differential-drive robot with wheel odometry and a Hokuyo-like laser.
struct SimulatorOptions {
  double speed_mps = 0.2;  // Cruise speed (slower where the turn rate caps it).
  double max_turn_rate_rad_s = 11.0 * kPi / 180.0;
  double lookahead_m = 0.35;  // Pure-pursuit lookahead along the path.
  double odometry_rate_hz = 100.0;
  double laser_rate_hz = 10.0;
  double laser_phase_s = 0.0042;            // Scans fall between odometry samples, as on a robot.
  double track_width_m = 0.33;              // Wheel separation.
  double wheel_sigma_per_sqrt_m = 0.002;    // Random wheel error: variance grows with distance.
  double left_wheel_scale_error = -0.0015;  // Systematic: wheel radii slightly off.
  double right_wheel_scale_error = 0.0015;
  bool laser_noise = true;  // Gaussian range noise of the scenario's sigma.
  // Retro-reflective posts: beams that hit a cylinder return intensity 2, others 0 (scans then
  // carry intensities); off: no intensities.
  bool reflective_posts = false;

  Status Validate() const;
};

// One odometry tick: the robot's true pose, its odometric pose (Player position2d, starting
// at the origin of the odometry frame) and, on laser ticks, a scan taken since the previous tick
// (scan.time < time: feed the scan before the odometry to keep the stream in time order).
struct SimulationStep {
  double time = 0.0;
  Pose2 true_pose;
  OdometryPose odometry;
  std::optional<LaserScan> scan;
};

// Seeded and reproducible: the same scenario, options and seed give the same steps.
class Simulator {
 public:
  Simulator(const Scenario& scenario, const SimulatorOptions& options, uint64_t seed);

  // Fills the next step; false once the robot has finished its laps.
  bool Next(SimulationStep* step);

  const Scenario& scenario() const { return scenario_; }

 private:
  void Control(double* v, double* omega);
  LaserScan Scan(double time, const Pose2& world_T_robot);
  Eigen::Vector2d PathPoint(double s) const;
  void UpdateProgress();

  Scenario scenario_;
  SimulatorOptions options_;
  std::mt19937_64 rng_;
  std::vector<double> cumulative_;  // Path length up to waypoint k (closed with waypoints[0]).
  double path_length_ = 0.0;
  double progress_ = 0.0;  // Arc length driven along the path, over all laps.
  Pose2 true_pose_;
  Pose2 odometry_pose_;
  int64_t tick_ = 0;
  double next_scan_time_ = 0.0;
  bool finished_ = false;
};

}  // namespace rsp::core

#endif  // RSP_CORE_SIM_SIMULATOR_H_
