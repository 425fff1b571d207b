#ifndef RSP_CLIENTS_DATASETS_DATASET_H_
#define RSP_CLIENTS_DATASETS_DATASET_H_

#include <Eigen/Core>
#include <cstdint>
#include <istream>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/common/pose2.h"
#include "core/common/status.h"
#include "core/motion/motion_model.h"
#include "core/sensor/measurements.h"
#include "proto/rsp/v1/rsp.pb.h"

// Recorded datasets turned into the service's sensor stream, with what ground truth they have.
// Readers live in the clients, not in core: a dataset is one more robot talking to the server.
namespace rsp::clients {

struct TimedPosition {
  double time = 0.0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
};

struct TimedPose {
  double time = 0.0;
  core::Pose2 pose;
};

using Trajectory = std::vector<std::pair<double, core::Pose2>>;  // (robot time, pose), sorted.

struct Dataset {
  std::string name;
  // In robot-time order, with the robot's own timestamps; sequence numbers are the streamer's.
  std::vector<rsp::v1::SensorMessage> messages;
  core::Pose2 initial_pose;         // World pose of the robot frame at the first message.
  std::string initial_pose_method;  // How the reader found it, for the report.
  std::string
      observation_model;  // How the reader turned readings into observations, if not as recorded.
  // The point on the robot that ground-truth positions refer to (Victoria Park: the GPS at the
  // laser; MRCLAM: the robot frame itself).
  core::Pose2 robot_T_reference;
  std::vector<TimedPosition> gps;  // Victoria Park: GPS fixes of the reference point.
  std::vector<TimedPose> truth;    // MRCLAM: Vicon poses of the robot.
  // MRCLAM: Vicon landmark positions by the identity observations carry (the barcode).
  std::map<int64_t, Eigen::Vector2d> landmark_truth;
  // Victoria Park raw scans: the ACFR detector's trees per scan, for scoring our extraction.
  // Empty when the folder has none (the run goes on, unscored).
  std::vector<core::ObservationSet> reference_detections;
  // MRCLAM: sightings of the other robots (subject 1-5 is robot 1-5), range and bearing to its
  // marker from the same camera model as the landmarks'. Left out of `messages` (a single
  // robot's session has no use for them) and counted in `dropped`; a team run uses them.
  struct RobotSighting {
    double time = 0.0;
    int robot = 0;  // The robot seen, 1 to 5.
    double range = 0.0;
    double bearing = 0.0;
  };
  std::vector<RobotSighting> robot_sightings;
  // What the reader left out of the stream, by reason ("sightings_of_robots": 12, ...), for the
  // report: nothing in a file is dropped without a count.
  std::map<std::string, int64_t> dropped;
  double duration_s = 0.0;  // Robot time from the first message to the last.
};

// Dead reckoning of the controls in `messages` from `start`: the pose at each control's time,
// every control held until the next one (as the session's motion model holds it); odometric
// poses (Player position2d) are taken as they come, their first at `start`.
Trajectory DeadReckon(const std::vector<rsp::v1::SensorMessage>& messages, const core::Pose2& start,
                      const core::MotionModel& model);

// Numeric rows of a text table: fields split on commas or whitespace; blank lines, '#' comments
// and a first line that is not numeric (a header) are skipped. Every row must have at least
// min_columns numbers; an error names the file and line.
core::Status ReadNumericTable(const std::string& path, size_t min_columns,
                              std::vector<std::vector<double>>* rows);
// The same from a stream; `name` stands for it in errors.
core::Status ReadNumericTable(std::istream& in, const std::string& name, size_t min_columns,
                              std::vector<std::vector<double>>* rows);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_DATASETS_DATASET_H_
