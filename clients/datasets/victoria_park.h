#ifndef RSP_CLIENTS_DATASETS_VICTORIA_PARK_H_
#define RSP_CLIENTS_DATASETS_VICTORIA_PARK_H_

#include <string>

#include "clients/datasets/dataset.h"
#include "core/motion/motion_model.h"

namespace rsp::clients {

// ACFR Victoria Park (Guivant & Nebot 2001), as described in the folder's SOURCE.md.
struct VictoriaParkOptions {
  // false: the ACFR tree detections of all 7249 scans, as range-bearing observations.
  // true: the raw laser scans (only 0-1999 exist), for the server's own tree extraction.
  bool raw_scans = false;
  int max_scans = -1;  // Stop after this many scans (and the odometry with them); -1: all.
  // The Ute (SOURCE.md): for the dead reckoning that fits the initial heading.
  core::AckermannOptions vehicle;
  core::Pose2 robot_T_laser{3.78, 0.5, 0.0};  // Laser and GPS antenna from the rear axle.
  // The initial heading is fitted to the GPS fixes while the dead-reckoned laser point is
  // within this path length of the start (see FitInitialHeading).
  double heading_fit_distance_m = 100.0;
};

// Reads odometry (as speed/steering controls), the scans or detections and the GPS fixes, and
// sets the initial pose from the first GPS fix and FitInitialHeading. With raw scans the
// detections are only the reference for scoring extraction: a folder without
// tree_detections.csv (or with no rows in it) gives no reference_detections.
core::Status ReadVictoriaPark(const std::string& folder, const VictoriaParkOptions& options,
                              Dataset* dataset);

// The initial heading from the data, not by hand: dead-reckon the laser point from the first
// GPS fix with heading 0, and take the rotation about that fix that best aligns (least squares,
// closed form: atan2 of the summed cross and dot products) the dead-reckoned points with the
// GPS fixes at the same times, over the first `fit_distance_m` of path. The controls are the
// dataset's (u0 = encoder speed, u1 = steering).
double FitInitialHeading(const std::vector<rsp::v1::SensorMessage>& messages,
                         const std::vector<TimedPosition>& gps,
                         const core::AckermannOptions& vehicle, const core::Pose2& robot_T_laser,
                         double fit_distance_m, int* fixes_used);

// One raw ACFR laser value (SOURCE.md): range in cm in the low 13 bits; 8000 cm or more is no
// return. Metres, or +inf for no return.
double AcfrLaserRange(uint32_t raw);
// Its intensity/reflectivity bits (raw >> 13): 0 for a normal return.
double AcfrLaserIntensity(uint32_t raw);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_DATASETS_VICTORIA_PARK_H_
