#ifndef RSP_PROTO_CONFIG_OPTIONS_H_
#define RSP_PROTO_CONFIG_OPTIONS_H_

#include <string>
#include <vector>

#include "core/pipeline/slam_pipeline.h"
#include "proto/rsp/v1/rsp.pb.h"

// SessionConfig <-> core::PipelineOptions. Every option is declared once, in the binding tables
// of config_options.cc (a proto field path and the options member it sets); both directions and
// the coverage test walk those tables.
namespace rsp::proto {

namespace pb = ::rsp::v1;

// Copies every field set in `config` over `options`, without validating. An unknown enum value
// is INVALID_ARGUMENT naming the field.
core::Status ApplyConfig(const pb::SessionConfig& config, core::PipelineOptions* options);

// The core defaults with `config` applied, validated (INVALID_ARGUMENT names the field): where
// a config enters, it is checked once and passed on as the validated type.
core::Status FromProto(const pb::SessionConfig& config, core::ValidPipelineOptions* options);
// The same, as the plain options (a client's copy of what its session will run).
core::Status FromProto(const pb::SessionConfig& config, core::PipelineOptions* options);

// Every option written out, so the config fully describes the session.
void ToProto(const core::PipelineOptions& options, pb::SessionConfig* config);

// The field paths the tables bind, below SessionConfig ("laser.min_range_m",
// "extractors.cylinders.min_points", ...): what the coverage test checks against the proto.
std::vector<std::string> BoundConfigPaths();

}  // namespace rsp::proto

#endif  // RSP_PROTO_CONFIG_OPTIONS_H_
