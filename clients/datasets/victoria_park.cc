#include "clients/datasets/victoria_park.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "clients/datasets/dataset_scoring.h"
#include "core/common/angle.h"
#include "core/common/rigid_fit.h"
#include "core/motion/motion_models.h"

namespace rsp::clients {
namespace {

constexpr int kRawBeams = 361;
constexpr int kBlockedBeams = 12;  // Beams 0-11 see the vehicle itself (SOURCE.md).

rsp::v1::SensorMessage Message(double time) {
  rsp::v1::SensorMessage message;
  message.set_time(time);
  return message;
}

}  // namespace

double AcfrLaserRange(uint32_t raw) {
  const uint32_t centimetres = raw & 0x1FFF;
  if (centimetres >= 8000) return std::numeric_limits<double>::infinity();
  return centimetres / 100.0;
}

double AcfrLaserIntensity(uint32_t raw) { return static_cast<double>(raw >> 13); }

double FitInitialHeading(const std::vector<rsp::v1::SensorMessage>& messages,
                         const std::vector<TimedPosition>& gps,
                         const core::AckermannOptions& vehicle, const core::Pose2& robot_T_laser,
                         double fit_distance_m, int* fixes_used) {
  const Eigen::Vector2d origin = gps.front().position;
  // Dead reckoning with heading 0, the laser point starting at the first fix.
  const core::Pose2 start =
      core::Pose2{origin.x(), origin.y(), 0.0}.Compose(robot_T_laser.Inverse());
  const Trajectory dead_reckoning = DeadReckon(messages, start, core::AckermannModel(vehicle));
  std::vector<Eigen::Vector2d> lasers, fixes;
  double path = 0.0;
  Eigen::Vector2d last = origin;
  auto walk_to = [&](const Eigen::Vector2d& laser) {  // Path length along the dead reckoning.
    path += (laser - last).norm();
    last = laser;
  };
  size_t next_sample = 0;
  for (size_t i = 1; i < gps.size(); ++i) {
    const auto pose = InterpolatePose(dead_reckoning, gps[i].time, kMaxEstimateGapS);
    if (!pose) continue;  // Before the first control, or in a gap.
    for (; next_sample < dead_reckoning.size() && dead_reckoning[next_sample].first < gps[i].time;
         ++next_sample) {
      walk_to(dead_reckoning[next_sample].second.TransformPoint(robot_T_laser.translation()));
    }
    const Eigen::Vector2d laser = pose->TransformPoint(robot_T_laser.translation());
    walk_to(laser);
    if (path > fit_distance_m) break;
    lasers.push_back(laser);
    fixes.push_back(gps[i].position);
  }
  if (fixes_used) *fixes_used = static_cast<int>(fixes.size());
  return core::FitRotationAbout(origin, lasers, fixes);
}

core::Status ReadVictoriaPark(const std::string& folder, const VictoriaParkOptions& options,
                              Dataset* dataset) {
  *dataset = Dataset();
  dataset->name = options.raw_scans ? "victoria-park-raw" : "victoria-park";
  dataset->robot_T_reference = options.robot_T_laser;
  std::vector<std::vector<double>> odometry, gps, scans, detections;
  RSP_RETURN_IF_ERROR(ReadNumericTable(folder + "/odometry.csv", 3, &odometry));
  RSP_RETURN_IF_ERROR(ReadNumericTable(folder + "/gps.csv", 3, &gps));
  // The ACFR detections are the observations of a processed run; a raw run only scores its own
  // extraction against them, so there they may be missing.
  const std::string detections_path = folder + "/tree_detections.csv";
  if (!options.raw_scans || std::filesystem::exists(detections_path)) {
    RSP_RETURN_IF_ERROR(ReadNumericTable(detections_path, 5, &detections));
  }
  if (options.raw_scans) {
    RSP_RETURN_IF_ERROR(
        ReadNumericTable(folder + "/laser_raw_first2000.csv", 2 + kRawBeams, &scans));
  } else {
    RSP_RETURN_IF_ERROR(ReadNumericTable(folder + "/laser_scan_times.csv", 2, &scans));
  }
  if (odometry.empty() || gps.empty() || scans.empty()) {
    return core::Status::InvalidArgument(folder + ": no odometry, GPS or scans");
  }
  if (options.max_scans >= 0 && static_cast<size_t>(options.max_scans) < scans.size()) {
    scans.resize(static_cast<size_t>(options.max_scans));
  }
  const double end_time = scans.back()[1] / 1000.0;

  // Detections grouped by scan index (the file is sorted by scan).
  std::vector<core::ObservationSet> trees(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) trees[i].time = scans[i][1] / 1000.0;
  for (const auto& row : detections) {
    const auto scan = static_cast<size_t>(row[0]);
    if (scan >= trees.size()) continue;
    core::RangeBearing tree;
    tree.range = row[2];
    tree.bearing = row[3] - core::kPi / 2.0;  // Laser frame 0..pi, pi/2 ahead -> body frame.
    tree.diameter = row[4];
    trees[scan].observations.push_back(tree);
  }

  // Merge the two streams in time order; a scan at the same time as an odometry sample goes
  // after it.
  std::vector<rsp::v1::SensorMessage>& out = dataset->messages;
  out.reserve(odometry.size() + scans.size());
  size_t s = 0;
  auto emit_scan = [&](size_t i) {
    auto message = Message(scans[i][1] / 1000.0);
    if (options.raw_scans) {
      auto* scan = message.mutable_scan();
      scan->set_angle_min(-core::kPi / 2.0);
      scan->set_angle_increment(core::kPi / 360.0);
      for (int k = 0; k < kRawBeams; ++k) {
        const double range = k < kBlockedBeams
                                 ? std::numeric_limits<double>::infinity()
                                 : AcfrLaserRange(static_cast<uint32_t>(scans[i][2 + k]));
        scan->add_ranges(static_cast<float>(range));
        scan->add_intensities(k < kBlockedBeams ? 0.0f
                                                : static_cast<float>(AcfrLaserIntensity(
                                                      static_cast<uint32_t>(scans[i][2 + k]))));
      }
    } else {
      auto* set = message.mutable_observations();
      for (const auto& tree : trees[i].observations) {
        auto* z = set->add_observations();
        z->set_range(tree.range);
        z->set_bearing(tree.bearing);
        z->set_diameter(tree.diameter);
      }
    }
    out.push_back(std::move(message));
  };
  for (const auto& row : odometry) {
    const double t = row[0] / 1000.0;
    while (s < scans.size() && scans[s][1] / 1000.0 < t) emit_scan(s++);
    if (t > end_time) break;
    auto message = Message(t);
    message.mutable_control()->set_u0(row[1]);
    message.mutable_control()->set_u1(row[2]);
    out.push_back(std::move(message));
  }
  while (s < scans.size()) emit_scan(s++);
  if (options.raw_scans && !detections.empty()) dataset->reference_detections = std::move(trees);

  for (const auto& row : gps) {
    const double t = row[0] / 1000.0;
    if (t > end_time) break;
    dataset->gps.push_back({t, {row[1], row[2]}});
  }
  int fixes = 0;
  const double heading =
      FitInitialHeading(out, dataset->gps, options.vehicle, options.robot_T_laser,
                        options.heading_fit_distance_m, &fixes);
  const Eigen::Vector2d start = dataset->gps.front().position;
  dataset->initial_pose =
      core::Pose2{start.x(), start.y(), heading}.Compose(options.robot_T_laser.Inverse());
  dataset->initial_pose_method =
      "first GPS fix; heading " + std::to_string(core::RadToDeg(heading)) +
      " deg, least-squares rotation of dead reckoning onto " + std::to_string(fixes) +
      " GPS fixes over the first " + std::to_string(options.heading_fit_distance_m) + " m";
  dataset->duration_s = out.back().time() - out.front().time();
  return core::Status::Ok();
}

}  // namespace rsp::clients
