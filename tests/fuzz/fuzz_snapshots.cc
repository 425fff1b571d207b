// A session loading arbitrary snapshot bytes (what a damaged or forged snapshot-N.pb would hand
// it past its CRC): the first byte picks the algorithm, the rest is the state. It must refuse
// what does not read back, never crash or allocate without bound.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/eval/experiment.h"
#include "core/sim/scenario.h"
#include "server/session/session.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp;
  if (size < 1) return 0;
  const core::Scenario scenario = core::CaseStudyOne();
  core::PipelineOptions options = core::DefaultPipelineOptions(scenario);
  options.algorithm = static_cast<core::Algorithm>(data[0] % 4);
  options.particles.pose_particles = 20;
  const std::string state(reinterpret_cast<const char*>(data + 1), size - 1);
  core::ValidPipelineOptions valid;
  if (!core::ValidPipelineOptions::Make(options, &valid).ok()) return 0;
  std::shared_ptr<server::Session> session;
  const core::Status status = server::Session::Create(
      "fuzz", valid, {scenario.initial_pose, Eigen::Matrix3d::Identity() * 1e-8}, {}, &session,
      {nullptr, [&](const auto& load, const auto&) { return load(state); }});
  if (status.ok()) session->Close();
  return 0;
}
