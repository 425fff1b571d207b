#ifndef RSP_CLIENTS_DATASETS_MRCLAM_H_
#define RSP_CLIENTS_DATASETS_MRCLAM_H_

#include <string>

#include "clients/datasets/dataset.h"

namespace rsp::clients {

// UTIAS MRCLAM (Leung et al., IJRR 2011), one robot of one dataset, from its 50 Hz resampled
// files (the folder's SOURCE.md).
struct MrclamOptions {
  int robot = 1;             // 1 to 5.
  double max_time_s = -1.0;  // Stop at this dataset time; negative: the whole run.
  // The camera's "range" is the barcode's depth along the optical axis (it comes from the
  // barcode's height in the image), so the range is depth / cos(bearing). Against Vicon the
  // raw value is off by -0.42 to -0.52 x range x bearing^2 on robots 1-5; depth predicts -0.5.
  bool range_is_depth = true;
  // Then subtracted from every range (a user's own correction; 0 by default). The camera's
  // offset differs per robot (the depth model's median error against Vicon is 0.09 to 0.17 m
  // on Dataset 1) and is not fitted here: the shipped config estimates it online
  // (calibration.range_bias).
  double range_offset_m = 0.0;
  // The robots act on a (v, omega) command some time after its time stamp (the controller's
  // latency and the wheels' acceleration): each command is applied this much later, rounded
  // to the 0.02 s grid (zero commands before the first).
  double command_delay_s = 0.0;
};

// Reads the robot's (v, omega) commands as controls, its barcode sightings of landmarks as
// range-bearing observations (the range from the camera model above) with the barcode as known id
// (sightings of other robots, of barcodes in neither list, before the first odometry row
// (negative times) or with no positive range are dropped and counted in `dropped`; those of
// other robots with a positive range are kept apart in `robot_sightings`), its Vicon
// poses as truth and the Vicon landmark positions by barcode. The initial pose is the first Vicon
// pose. From 1000 s on the files print times to 0.1 s only: odometry and truth times come from
// their 0.02 s grid, and a sighting keeps its printed time (up to 0.05 s off).
core::Status ReadMrclam(const std::string& folder, const MrclamOptions& options, Dataset* dataset);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_DATASETS_MRCLAM_H_
