#ifndef RSP_SERVER_SESSION_SESSION_TYPES_H_
#define RSP_SERVER_SESSION_SESSION_TYPES_H_

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "core/filter/slam_filter.h"
#include "core/pipeline/consistency_monitor.h"
#include "core/pipeline/team_pipeline.h"
#include "core/sensor/measurements.h"

// The session layer's own message types: plain structs, no protobuf, so the session machinery
// can be driven (and run under ThreadSanitizer) without gRPC.
namespace rsp::server {

// Other robots of a team seen by the input's robot at one time (RobotSighting.observer is the
// input's robot_id).
struct RobotSightings {
  double time = 0.0;
  std::vector<core::RobotSighting> sightings;
};
inline constexpr int kMaxRobotSightingsPerMessage = 64;

// The input's robot joins the running team (SensorMessage.join_team) at `time`.
struct TeamJoin {
  double time = 0.0;
  core::PoseEstimate start;
  bool unknown_start = false;
};

// One sensor message of one client stream. A message that could not even be decoded carries
// its error in `rejected`: the worker reports it in sequence order without applying anything.
struct SensorInput {
  std::string stream_id;
  uint64_t sequence = 0;
  core::Status rejected;
  std::variant<core::OdometryPose, core::ControlInput, core::LaserScan, core::ObservationSet,
               core::EndOfInput, RobotSightings, TeamJoin>
      payload;
  int robot_id = 0;  // Which of the session's robots (0 for a single-robot session).
  // The rsp.v1.SensorMessage as it arrived, kept for a durable session's journal (empty
  // otherwise, or when the message was rejected before it was decoded).
  std::string wire;
  // MessageDigest of those bytes, what a re-send is compared with; 0: not known.
  uint64_t digest = 0;
  // Refused before it had a place in the stream's order (over a rate limit, or sequence 0):
  // neither journaled nor applied, and the stream's sequence stays, so the client may send it
  // again. `rejected` says why.
  bool unrecorded = false;
};

// What became of one input: applied (ok), rejected with a reason, or skipped as a duplicate.
struct InputOutcome {
  uint64_t sequence = 0;
  core::Status status;
  bool duplicate = false;
  // The input jumped over [skipped_first, skipped_last] of its stream (0, 0: no jump).
  uint64_t skipped_first = 0;
  uint64_t skipped_last = 0;
  // Not acknowledged: the journal cannot make the input durable (a full disk), or the session
  // closed before applying it. The stream ends with `status`; the client resends what was not
  // acknowledged once the session takes input again.
  bool unacknowledged = false;
};

// Receives the outcomes of one stream's inputs, in order: from the session's worker thread, or
// for a durable session from its journal's commit thread.
class OutcomeSink {
 public:
  virtual ~OutcomeSink() = default;
  virtual void OnOutcome(const InputOutcome& outcome) = 0;
  // Several consecutive outcomes of the stream at once (a batch's): one ack for them all.
  virtual void OnOutcomes(const std::vector<InputOutcome>& outcomes) {
    for (const InputOutcome& outcome : outcomes) OnOutcome(outcome);
  }
  // The queue has room again after an Enqueue that found it full.
  virtual void OnQueueSpace() = 0;
};

// One published robot pose (the mean, without covariance): the session's trajectory, and the
// poses a conflated update carries.
struct TimedPose {
  double robot_time = 0.0;
  core::Pose2 pose;
  int robot_id = 0;
};

// A team robot's published pose, on its own clock; own_frame: not merged yet, in a frame of
// its own.
struct RobotState {
  int robot_id = 0;
  double robot_time = 0.0;
  core::PoseEstimate pose;
  bool own_frame = false;
};

// An update's wire form, made by the first watcher that sends it and reused by every other whose
// copy is the same (not merged since, the same conflated count, the same message limit): the
// fan-out encodes an update once, not once per watcher. The session layer only makes it; the
// API layer (server/api/watch_reactor.cc) fills it.
struct EncodedUpdate {
  std::mutex mutex;  // Guards everything below.
  bool made = false;
  uint64_t conflated_updates = 0;
  size_t max_message_bytes = 0;
  std::vector<std::pair<std::string, bool>> parts;  // Serialized messages, and "final" each.
};

// A change of the session's estimate, as sent to a watcher: a snapshot (the whole map) or a
// delta (landmarks added or moved, landmarks removed), each with the current pose.
struct SessionUpdate {
  double robot_time = 0.0;
  uint64_t applied_messages = 0;
  bool snapshot = false;
  core::PoseEstimate pose;
  std::vector<core::LandmarkEstimate> landmarks;
  std::vector<int64_t> removed_landmarks;
  uint64_t conflated_updates = 0;
  // The poses (robot time, mean) of updates merged into this one, for watchers that keep them.
  std::vector<TimedPose> passed_poses;
  bool final = false;
  // Trajectory poses from this index on were revised (see Session::Trajectory).
  std::optional<uint64_t> trajectory_revised_from;
  // The estimate's health: in a snapshot, and in the update where its state changed.
  std::optional<core::ConsistencyReport> consistency;
  // A team session: the robot whose pose this is, and whether it is in a frame of its own; a
  // snapshot has every robot, and merges since the last update (all, in a snapshot).
  int robot_id = 0;
  bool own_frame = false;
  std::vector<RobotState> robots;
  std::vector<core::TeamMerge> merges;
  // Shared by the copies the watchers' queues hold of one published update (null: encoded by
  // its watcher alone, as a merged or a snapshot update is).
  std::shared_ptr<EncodedUpdate> encoded;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_SESSION_TYPES_H_
