#ifndef RSP_CLIENTS_EVAL_DATASET_EXPERIMENT_H_
#define RSP_CLIENTS_EVAL_DATASET_EXPERIMENT_H_

#include <chrono>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "clients/datasets/dataset.h"
#include "clients/datasets/dataset_scoring.h"
#include "clients/lib/rsp_client.h"

namespace rsp::clients {

struct DatasetRunOptions {
  std::string server;      // HOST:PORT (a link emulator's port, for a run over a poor link).
  std::string session_id;  // Empty: the client proposes "<dataset>-<random hex>".
  rsp::v1::SessionConfig config;
  double watch_pose_rate_hz = 10.0;  // The live watcher's pose rate (robot time).
  // A map file to start from (CreateSessionFromMap) in `mode`; empty: a mapping session.
  std::string map_file;
  rsp::v1::SessionMode mode = rsp::v1::SESSION_MODE_MAPPING;
  bool relocalize = false;                  // Localization without a start pose.
  std::string save_map;                     // Non-empty: the final map is exported to this file.
  bool keep_session = false;                // Left on the server at the end (else deleted).
  std::chrono::milliseconds batch_ms{100};  // The streamers' (StreamerOptions::batch_ms).
  // Called now and then from the streaming thread with the robot time reached.
  std::function<void(double robot_time)> on_progress;
};

// What a run through the server gives back.
struct DatasetRun {
  std::string session_id;
  Trajectory trajectory;  // The session's trajectory at the end, revisions applied (GetTrajectory).
  Trajectory online_trajectory;  // The live watcher's poses as first published (causal).
  std::vector<core::LandmarkEstimate> landmarks;  // The final map (GetMap).
  core::PoseEstimate final_pose;                  // With the map, and its covariance.
  rsp::v1::StatsResponse stats;
  uint64_t messages = 0;
  uint64_t bytes_sent = 0;
  int stream_reconnects = 0;
  uint64_t rejected = 0;
  std::string first_rejection;  // The server's message for the first rejected message.
  int64_t watcher_updates = 0;
  int watcher_reconnects = 0;
  uint64_t watcher_conflated = 0;
  double wall_time_s = 0.0;
};

// Creates a session from `options.config` at the dataset's initial pose, streams every message
// into it (resuming across broken links without loss or duplication) while a watcher follows
// it live, then reads the trajectory, map and stats and deletes the session. Calls that fail
// UNAVAILABLE on a cut link are retried where repeating them is safe.
core::Status RunDatasetThroughServer(const Dataset& dataset, const DatasetRunOptions& options,
                                     DatasetRun* run);

// Several robots in one team session (CreateSessionRequest.team: `team`, its robots' starts
// filled from the datasets' initial poses; robot r is robots[r]). Each robot streams on a
// stream of its own ("robot-<r>"), every message sent in one robot-time order, and with
// `sightings` its sightings of the others (Dataset::robot_sightings; `team_index` maps a
// sighted robot's number to its index, others are left out and counted in `sightings_left`).
// runs[r]: robot r's trajectory (and online one), pose, the team's map and stats.
core::Status RunTeamThroughServer(const std::vector<const Dataset*>& robots,
                                  const std::map<int, int>& team_index,
                                  const DatasetRunOptions& options, const rsp::v1::TeamConfig& team,
                                  bool sightings, std::vector<DatasetRun>* runs,
                                  int64_t* sightings_left);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_DATASET_EXPERIMENT_H_
