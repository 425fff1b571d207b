#ifndef RSP_CLIENTS_EVAL_REMOTE_EXPERIMENT_H_
#define RSP_CLIENTS_EVAL_REMOTE_EXPERIMENT_H_

#include <chrono>
#include <functional>
#include <string>

#include "core/eval/experiment.h"

namespace rsp::clients {

struct RemoteOptions {
  std::string server;         // HOST:PORT of rsp-server.
  std::string session_id;     // Proposed id; empty lets the server choose.
  bool realtime = false;      // Pace the stream at the robot's clock instead of flat out.
  bool keep_session = false;  // Leave the session on the server afterwards.
  std::chrono::milliseconds batch_ms{100};  // The streamer's (StreamerOptions::batch_ms).
};

struct RemoteFacts {
  std::string session_id;
  uint64_t bytes_sent = 0;
  int reconnects = 0;
  uint64_t rejected = 0;
  uint64_t conflated_updates = 0;
  int64_t watcher_updates = 0;
  int watcher_reconnects = 0;
  // Scan ticks of the run with no estimate the watcher heard of: not scored (a whole run's
  // score has none).
  uint64_t expected_samples = 0;
  uint64_t missed_samples = 0;
  uint64_t samples_from_trajectory = 0;  // Scored with GetTrajectory's pose: the watcher missed it.
};

// The same experiment as RunSimulatedExperiment, run through a server: creates a session from
// `options`, streams the simulated robot into it, collects the estimate with a watcher, reads the
// final map and the stage timing from the server, and scores it against the ground truth.
core::Status RunRemoteExperiment(const RemoteOptions& remote, const core::Scenario& scenario,
                                 const core::SimulatorOptions& simulator,
                                 const core::PipelineOptions& options, uint64_t seed,
                                 core::ExperimentResult* result, RemoteFacts* facts);

// The experiment with the robot outside: creates the session from `options` and watches it,
// calls on_ready(session id), and waits while another client feeds it the same simulated run
// (rsp-player-bridge reading rsp-player-sim, say) until the whole run is applied; then scores it
// like RunRemoteExperiment. The ground truth is regenerated here from the scenario and seed (the
// simulator is deterministic). Estimate times are matched to the truth within 1 ms (Player
// timestamps travel as epoch seconds). Fails if the run stalls for timeout_s.
core::Status RunExternalRobotExperiment(const RemoteOptions& remote, const core::Scenario& scenario,
                                        const core::SimulatorOptions& simulator,
                                        const core::PipelineOptions& options, uint64_t seed,
                                        double timeout_s,
                                        const std::function<void(const std::string&)>& on_ready,
                                        core::ExperimentResult* result, RemoteFacts* facts);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_REMOTE_EXPERIMENT_H_
