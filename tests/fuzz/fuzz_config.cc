// Session configs in text and JSON form, converted and validated as CreateSession does; a valid
// one small enough is built into a pipeline.
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/pipeline/slam_pipeline.h"
#include "proto/config_file.h"
#include "proto/config_options.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);  // Parse errors come back as statuses.
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace rsp;
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (const bool json : {false, true}) {
    v1::SessionConfig config;
    const core::Status parsed =
        json ? proto::ParseConfigJson(text, &config) : proto::ParseConfigText(text, &config);
    if (!parsed.ok()) continue;
    core::PipelineOptions options;
    if (!proto::FromProto(config, &options).ok() || !options.Validate().ok()) continue;
    v1::SessionConfig round_trip;
    proto::ToProto(options, &round_trip);
    if (core::EstimatePeakMemoryBytes(options) > (64u << 20)) continue;  // Bounded, not built.
    std::unique_ptr<core::SlamPipeline> pipeline;
    core::SlamPipeline::Create(options, {{0, 0, 0}, Eigen::Matrix3d::Identity() * 1e-6}, &pipeline);
  }
  return 0;
}
