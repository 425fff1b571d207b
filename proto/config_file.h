#ifndef RSP_PROTO_CONFIG_FILE_H_
#define RSP_PROTO_CONFIG_FILE_H_

#include <string>

#include "core/common/status.h"
#include "core/pipeline/pipeline_options.h"
#include "proto/rsp/v1/rsp.pb.h"

namespace rsp::proto {

// Parses a SessionConfig in protobuf text format; unknown fields and syntax errors are
// INVALID_ARGUMENT with the line and column.
core::Status ParseConfigText(const std::string& text, rsp::v1::SessionConfig* config);

// Parses a SessionConfig in protobuf's JSON mapping; unknown fields are rejected.
core::Status ParseConfigJson(const std::string& json, rsp::v1::SessionConfig* config);

// Reads a config file: JSON when the name ends in .json, text format otherwise.
core::Status LoadConfigFile(const std::string& path, rsp::v1::SessionConfig* config);

// Reads a TeamConfig file (CreateSessionRequest.team): protobuf text, with the first error's
// line and column, or JSON when the name ends in .json.
core::Status LoadTeamConfigFile(const std::string& path, rsp::v1::TeamConfig* team);

// Reads a config file into pipeline options (an in-process run's, a bench's).
core::Status LoadPipelineOptions(const std::string& path, core::PipelineOptions* options);

}  // namespace rsp::proto

#endif  // RSP_PROTO_CONFIG_FILE_H_
