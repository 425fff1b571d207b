#include "clients/datasets/mrclam.h"

#include <cmath>
#include <map>

namespace rsp::clients {
namespace {

constexpr int kRobots = 5;       // Subjects 1-5 are the robots, 6-20 the landmarks.
constexpr double kGridS = 0.02;  // The resampled files' time step.

// The files print times with 5 significant digits, so from 1000 s on they repeat (1000, 1000,
// 1000, 1000.1, ...). The rows are on a 0.02 s grid from 0, so a row's time is its index times
// the step; the printed time must agree to within its rounding.
core::Status GridTimes(const std::string& path, std::vector<std::vector<double>>* rows) {
  for (size_t i = 0; i < rows->size(); ++i) {
    const double t = static_cast<double>(i) * kGridS;
    if (std::abs((*rows)[i][0] - t) > 0.051) {
      return core::Status::InvalidArgument(path + ": row " + std::to_string(i + 1) + " has time " +
                                           std::to_string((*rows)[i][0]) + ", expected about " +
                                           std::to_string(t) + " (a 0.02 s grid from 0)");
    }
    (*rows)[i][0] = t;
  }
  return core::Status::Ok();
}

}  // namespace

core::Status ReadMrclam(const std::string& folder, const MrclamOptions& options, Dataset* dataset) {
  if (options.robot < 1 || options.robot > kRobots) {
    return core::Status::InvalidArgument("MRCLAM robot must be 1 to 5, got " +
                                         std::to_string(options.robot));
  }
  *dataset = Dataset();
  dataset->name = "mrclam-robot" + std::to_string(options.robot);
  const std::string prefix = folder + "/sampled_50Hz/Robot" + std::to_string(options.robot) + "_";
  std::vector<std::vector<double>> barcodes, landmarks, odometry, measurements, truth;
  RSP_RETURN_IF_ERROR(ReadNumericTable(folder + "/Barcodes.dat", 2, &barcodes));
  RSP_RETURN_IF_ERROR(ReadNumericTable(folder + "/Landmark_Groundtruth.dat", 3, &landmarks));
  RSP_RETURN_IF_ERROR(ReadNumericTable(prefix + "Odometry.dat", 3, &odometry));
  RSP_RETURN_IF_ERROR(ReadNumericTable(prefix + "Measurement.dat", 4, &measurements));
  RSP_RETURN_IF_ERROR(ReadNumericTable(prefix + "Groundtruth.dat", 4, &truth));
  if (odometry.empty() || truth.empty()) {
    return core::Status::InvalidArgument(prefix + "*: no odometry or ground truth");
  }
  RSP_RETURN_IF_ERROR(GridTimes(prefix + "Odometry.dat", &odometry));
  RSP_RETURN_IF_ERROR(GridTimes(prefix + "Groundtruth.dat", &truth));

  std::map<int, int64_t> barcode_of_subject;
  for (const auto& row : barcodes)
    barcode_of_subject[static_cast<int>(row[0])] = static_cast<int64_t>(row[1]);
  std::map<int64_t, int> subject_of_barcode;
  for (const auto& [subject, barcode] : barcode_of_subject) subject_of_barcode[barcode] = subject;
  for (const auto& row : landmarks) {
    const auto it = barcode_of_subject.find(static_cast<int>(row[0]));
    if (it == barcode_of_subject.end()) {
      return core::Status::InvalidArgument(folder + "/Landmark_Groundtruth.dat: subject " +
                                           std::to_string(static_cast<int>(row[0])) +
                                           " has no barcode");
    }
    dataset->landmark_truth[it->second] = {row[1], row[2]};
  }

  const double end = options.max_time_s >= 0.0 ? options.max_time_s : odometry.back()[0];
  auto& dropped = dataset->dropped;
  dropped = {{"sightings_of_robots_or_unknown_barcodes", 0},
             {"sightings_before_first_odometry", 0},
             {"sightings_without_positive_range", 0}};
  size_t m = 0;
  // Sightings stamped before the odometry starts (the files have some at negative times) have
  // no motion to sit on: dropped, not folded into the first step.
  for (; m < measurements.size() && measurements[m][0] < odometry.front()[0] - 1e-6; ++m) {
    ++dropped["sightings_before_first_odometry"];
  }
  auto& out = dataset->messages;
  const auto delay_rows = static_cast<ptrdiff_t>(std::lround(options.command_delay_s / kGridS));
  for (size_t i = 0; i < odometry.size(); ++i) {
    const double t = odometry[i][0];
    if (t > end) break;
    const ptrdiff_t command = static_cast<ptrdiff_t>(i) - delay_rows;
    const bool acting = command >= 0 && command < static_cast<ptrdiff_t>(odometry.size());
    rsp::v1::SensorMessage control;
    control.set_time(t);
    control.mutable_control()->set_u0(acting ? odometry[command][1] : 0.0);
    control.mutable_control()->set_u1(acting ? odometry[command][2] : 0.0);
    out.push_back(std::move(control));
    // The sightings at this grid time (measurements sit on the same 0.02 s grid).
    rsp::v1::SensorMessage sightings;
    sightings.set_time(t);
    for (; m < measurements.size() && measurements[m][0] <= t + 1e-6; ++m) {
      const auto barcode = static_cast<int64_t>(measurements[m][1]);
      const auto it = subject_of_barcode.find(barcode);
      const double bearing = measurements[m][3];
      double range = measurements[m][2];
      if (options.range_is_depth) range /= std::cos(bearing);
      range -= options.range_offset_m;
      if (it == subject_of_barcode.end() || it->second <= kRobots) {
        ++dropped["sightings_of_robots_or_unknown_barcodes"];
        if (it != subject_of_barcode.end() && range > 0.0) {
          dataset->robot_sightings.push_back({t, it->second, range, bearing});
        }
        continue;
      }
      if (!(range > 0.0)) {
        ++dropped["sightings_without_positive_range"];
        continue;
      }
      auto* z = sightings.mutable_observations()->add_observations();
      z->set_range(range);
      z->set_bearing(bearing);
      z->set_known_id(barcode);
    }
    if (sightings.has_observations()) out.push_back(std::move(sightings));
  }
  for (const auto& row : truth) {
    if (row[0] > end) break;
    dataset->truth.push_back({row[0], {row[1], row[2], row[3]}});
  }
  dataset->initial_pose = dataset->truth.front().pose;
  dataset->initial_pose_method = "first Vicon pose";
  dataset->observation_model =
      std::string(options.range_is_depth ? "range = depth / cos(bearing)" : "range as recorded") +
      " - " + std::to_string(options.range_offset_m) + " m; commands applied " +
      std::to_string(options.command_delay_s) + " s after their time stamps";
  dataset->duration_s = out.back().time() - out.front().time();
  return core::Status::Ok();
}

}  // namespace rsp::clients
