#include "core/sim/simulator.h"

#include <algorithm>
#include <cmath>

#include "core/common/validate.h"
#include "core/filter/random.h"
#include "core/motion/motion_model.h"

namespace rsp::core {

Status SimulatorOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckPositive(speed_mps, "sim.speed_mps"));
  RSP_RETURN_IF_ERROR(CheckPositive(max_turn_rate_rad_s, "sim.max_turn_rate_rad_s"));
  RSP_RETURN_IF_ERROR(CheckPositive(lookahead_m, "sim.lookahead_m"));
  RSP_RETURN_IF_ERROR(CheckPositive(odometry_rate_hz, "sim.odometry_rate_hz"));
  RSP_RETURN_IF_ERROR(CheckPositive(laser_rate_hz, "sim.laser_rate_hz"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(laser_phase_s, "sim.laser_phase_s"));
  RSP_RETURN_IF_ERROR(CheckPositive(track_width_m, "sim.track_width_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(wheel_sigma_per_sqrt_m, "sim.wheel_sigma_per_sqrt_m"));
  return Status::Ok();
}

Simulator::Simulator(const Scenario& scenario, const SimulatorOptions& options, uint64_t seed)
    : scenario_(scenario), options_(options), rng_(seed), true_pose_(scenario.initial_pose) {
  const auto& points = scenario_.waypoints;
  const size_t segments = scenario_.closed_loop ? points.size() : points.size() - 1;
  cumulative_.push_back(0.0);
  for (size_t k = 0; k < segments; ++k) {
    path_length_ += (points[(k + 1) % points.size()] - points[k]).norm();
    cumulative_.push_back(path_length_);
  }
  next_scan_time_ = options_.laser_phase_s;
}

Eigen::Vector2d Simulator::PathPoint(double s) const {
  const auto& points = scenario_.waypoints;
  if (scenario_.closed_loop) {
    s = std::fmod(s, path_length_);
  } else {
    s = std::clamp(s, 0.0, path_length_);
  }
  const size_t k = std::min<size_t>(
      std::upper_bound(cumulative_.begin(), cumulative_.end(), s) - cumulative_.begin() - 1,
      cumulative_.size() - 2);
  const Eigen::Vector2d a = points[k], b = points[(k + 1) % points.size()];
  const double length = cumulative_[k + 1] - cumulative_[k];
  return a + (b - a) * ((s - cumulative_[k]) / length);
}

void Simulator::UpdateProgress() {
  // Advance the path parameter to the point nearest the robot within a short window ahead.
  const Eigen::Vector2d p = true_pose_.translation();
  double best_s = progress_, best_d = (PathPoint(progress_) - p).norm();
  for (double ds = 0.005; ds <= 0.3; ds += 0.005) {
    const double d = (PathPoint(progress_ + ds) - p).norm();
    if (d < best_d) best_d = d, best_s = progress_ + ds;
  }
  progress_ = best_s;
}

void Simulator::Control(double* v, double* omega) {
  const double total = path_length_ * scenario_.laps;
  const double target_s = std::min(progress_ + options_.lookahead_m, total);
  const Eigen::Vector2d target = PathPoint(target_s);
  const Eigen::Vector2d delta = target - true_pose_.translation();
  const double alpha = WrapAngle(std::atan2(delta.y(), delta.x()) - true_pose_.theta);
  const double distance = std::max(delta.norm(), 1e-3);
  // Pure pursuit: curvature 2 sin(alpha) / L; slow down where the turn rate would exceed its cap.
  const double curvature = 2.0 * std::sin(alpha) / distance;
  *v = options_.speed_mps;
  if (std::abs(curvature) * *v > options_.max_turn_rate_rad_s) {
    *v = options_.max_turn_rate_rad_s / std::abs(curvature);
  }
  if (std::abs(alpha) > 0.5 * kPi) *v = 0.0;  // Turn in place towards a target behind.
  *omega =
      std::clamp(*v > 0.0 ? curvature * *v : std::copysign(options_.max_turn_rate_rad_s, alpha),
                 -options_.max_turn_rate_rad_s, options_.max_turn_rate_rad_s);
}

LaserScan Simulator::Scan(double time, const Pose2& world_T_robot) {
  const LaserOptions& laser = scenario_.laser;
  LaserScan scan;
  scan.time = time;
  scan.angle_min = -0.5 * laser.field_of_view_rad;
  scan.angle_increment = laser.angular_resolution_rad;
  scan.ranges.resize(laser.beam_count);
  if (options_.reflective_posts) scan.intensities.resize(laser.beam_count);
  const Pose2 sensor = world_T_robot.Compose(laser.robot_T_sensor);
  for (int i = 0; i < laser.beam_count; ++i) {
    const double angle = sensor.theta + scan.angle_min + i * scan.angle_increment;
    bool post = false;
    const double range =
        CastRay(scenario_.world, sensor.translation(), {std::cos(angle), std::sin(angle)},
                scenario_.laser_physical_range_m, &post);
    if (options_.reflective_posts) scan.intensities[i] = post ? 2.0 : 0.0;
    const bool hit = range < scenario_.laser_physical_range_m;
    // Ranges as the device sends them: 32-bit floats (Player, and rsp.v1 on the wire).
    scan.ranges[i] =
        static_cast<float>(hit && options_.laser_noise
                               ? std::max(0.0, range + laser.range_sigma_m * StandardNormal(rng_))
                               : range);
  }
  return scan;
}

bool Simulator::Next(SimulationStep* step) {
  if (finished_) return false;
  const double dt = 1.0 / options_.odometry_rate_hz;
  const double time = tick_ * dt;
  step->scan.reset();
  if (tick_ > 0) {
    double v = 0.0, omega = 0.0;
    Control(&v, &omega);
    const Increment truth{v * dt, omega * dt};
    // A scan due within this tick is taken from the true pose at its own time.
    if (next_scan_time_ <= time) {
      const double fraction = (next_scan_time_ - (time - dt)) / dt;
      const Pose2 at_scan =
          ApplyArc(true_pose_, {truth.distance * fraction, truth.dtheta * fraction}).pose;
      step->scan = Scan(next_scan_time_, at_scan);
      next_scan_time_ += 1.0 / options_.laser_rate_hz;
    }
    true_pose_ = ApplyArc(true_pose_, truth).pose;
    UpdateProgress();

    // Wheel encoders: true wheel travel with scale error and random error growing with distance.
    const double half_track = 0.5 * options_.track_width_m;
    const double right = truth.distance + truth.dtheta * half_track;
    const double left = truth.distance - truth.dtheta * half_track;
    const double sigma = options_.wheel_sigma_per_sqrt_m;
    const double right_measured = right * (1.0 + options_.right_wheel_scale_error) +
                                  sigma * std::sqrt(std::abs(right)) * StandardNormal(rng_);
    const double left_measured = left * (1.0 + options_.left_wheel_scale_error) +
                                 sigma * std::sqrt(std::abs(left)) * StandardNormal(rng_);
    const Increment measured{0.5 * (right_measured + left_measured),
                             (right_measured - left_measured) / options_.track_width_m};
    odometry_pose_ = ApplyArc(odometry_pose_, measured).pose;
  }
  step->time = time;
  step->true_pose = true_pose_;
  step->odometry = {time, odometry_pose_};
  ++tick_;
  const double total = path_length_ * scenario_.laps;
  if (progress_ >= total - 0.02 || tick_ > static_cast<int64_t>(1e8)) finished_ = true;
  return true;
}

}  // namespace rsp::core
