// What the service costs on top of the pipeline: bytes on the wire per message (odometry, raw
// scans, extracted observations), and the time per message through a real rsp-server on
// loopback (in this process, its own gRPC threads) against the same messages applied to an
// in-process pipeline. The difference is gRPC + protobuf + queueing per message.
//
//   service_cost_bench [--seconds 120]   (robot seconds of Case Study One streamed)
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "clients/lib/rsp_client.h"
#include "common/command_line.h"
#include "core/eval/experiment.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "server/rsp_server.h"

namespace {

using namespace rsp;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

int main(int argc, char** argv) {
  double seconds = 120.0;
  CLI::App app("Bytes per message and the cost of a message through rsp-server.",
               "service_cost_bench");
  app.add_option("--seconds", seconds, "robot seconds streamed")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  const core::Scenario scenario = core::CaseStudyOne();
  const core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  core::Simulator simulator(scenario, {}, 1);
  std::vector<v1::SensorMessage> messages;
  size_t odometry_bytes = 0, scan_bytes = 0, observation_bytes = 0, cylinders = 0;
  int odometry = 0, scans = 0, observation_sets = 0;
  const auto extractor = core::MakeFeatureExtractor(options.laser, options.extractors,
                                                    options.fuse_detections_within_m);
  for (core::SimulationStep step; simulator.Next(&step) && step.time < seconds;) {
    if (step.scan) {
      messages.push_back(proto::ToProto(0, *step.scan));
      scan_bytes += messages.back().ByteSizeLong();
      ++scans;
      core::ObservationSet set;
      if (extractor->Extract(*step.scan, &set).ok()) {
        observation_bytes += proto::ToProto(0, set).ByteSizeLong();
        cylinders += set.observations.size();
        ++observation_sets;
      }
    }
    messages.push_back(proto::ToProto(0, step.odometry));
    odometry_bytes += messages.back().ByteSizeLong();
    ++odometry;
  }
  std::printf("bytes per message (protobuf, before gRPC framing):\n");
  std::printf("  odometry pose          %8.1f\n", double(odometry_bytes) / odometry);
  std::printf("  raw scan (%d beams)   %8.1f\n", options.laser.beam_count,
              double(scan_bytes) / scans);
  std::printf("  extracted observations %8.1f  (%.1f cylinders per scan)\n",
              double(observation_bytes) / observation_sets, double(cylinders) / observation_sets);
  std::printf("  per robot second: raw %.1f KB, extracted %.1f KB\n",
              (odometry_bytes + scan_bytes) / seconds / 1e3,
              (odometry_bytes + observation_bytes) / seconds / 1e3);

  // In process: the same messages straight into a pipeline.
  core::PoseEstimate initial{scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8};
  std::unique_ptr<core::SlamPipeline> pipeline;
  if (!core::SlamPipeline::Create(options, initial, &pipeline).ok()) return 1;
  const auto local_start = Clock::now();
  core::Simulator replay(scenario, {}, 1);
  for (core::SimulationStep step; replay.Next(&step) && step.time < seconds;) {
    if (step.scan) pipeline->AddScan(*step.scan);
    pipeline->AddOdometry(step.odometry);
  }
  const double local_s = Seconds(Clock::now() - local_start);

  // Through a server on loopback: stream everything, wait for the last acknowledgement.
  server::ServerOptions server_options;
  server_options.listen = "127.0.0.1:0";
  std::unique_ptr<server::RspServer> server;
  if (const core::Status status = server::RspServer::Start(server_options, &server); !status.ok()) {
    std::fprintf(stderr, "server: %s\n", status.message().c_str());
    return 1;
  }
  auto channel = clients::MakeChannel("127.0.0.1:" + std::to_string(server->port()));
  clients::SlamClient client(channel);
  v1::SessionConfig config;
  proto::ToProto(options, &config);
  v1::Session session;
  if (!client.CreateSession("cost", config, scenario.initial_pose, &session).ok()) return 1;
  const auto remote_start = Clock::now();
  {
    clients::SensorStreamer streamer(channel, {"cost"});
    for (const auto& message : messages) {
      if (!streamer.Send(message).ok()) return 1;
    }
    if (!streamer.Finish().ok()) return 1;
  }
  const double remote_s = Seconds(Clock::now() - remote_start);
  server->Shutdown();
  const double n = static_cast<double>(messages.size());
  std::printf("\n%zu messages (%d odometry, %d scans), %.0f robot seconds:\n", messages.size(),
              odometry, scans, seconds);
  std::printf("  in-process pipeline   %8.2f us per message\n", 1e6 * local_s / n);
  std::printf("  through rsp-server    %8.2f us per message (streamed, acknowledged)\n",
              1e6 * remote_s / n);
  std::printf("  service overhead      %8.2f us per message (%.1fx)\n",
              1e6 * (remote_s - local_s) / n, remote_s / local_s);
  return 0;
}
