#ifndef RSP_SERVER_API_CONVERSION_H_
#define RSP_SERVER_API_CONVERSION_H_

#include <grpcpp/support/status.h>

#include <string>

#include "core/pipeline/slam_pipeline.h"
#include "proto/rsp/v1/rsp.pb.h"
#include "server/session/session_types.h"

// Every proto <-> core conversion of RSP, in one place (server and clients share it).
namespace rsp::api {

namespace pb = ::rsp::v1;

// The one mapping from core errors to gRPC statuses.
grpc::Status ToGrpcStatus(const core::Status& status);

// Config: unset fields keep the core defaults; the result is validated (INVALID_ARGUMENT names
// the field).
core::Status FromProto(const pb::SessionConfig& config, core::PipelineOptions* options);
void ToProto(const core::PipelineOptions& options, pb::SessionConfig* config);

// Initial pose and covariance of a CreateSessionRequest.
core::Status FromProto(const pb::CreateSessionRequest& request, core::PoseEstimate* initial);

// A sensor message (not `open`) of stream `stream_id`. Observations without a covariance get
// the configured observation noise.
core::Status FromProto(const pb::SensorMessage& message, const std::string& stream_id,
                       const core::PipelineOptions& options, server::SensorInput* input);

pb::SensorMessage ToProto(uint64_t sequence, const core::OdometryPose& odometry);
pb::SensorMessage ToProto(uint64_t sequence, const core::ControlInput& control);
pb::SensorMessage ToProto(uint64_t sequence, const core::LaserScan& scan);
pb::SensorMessage ToProto(uint64_t sequence, const core::ObservationSet& observations);

void ToProto(const core::PoseEstimate& pose, pb::PoseEstimate* out);
void ToProto(const core::LandmarkEstimate& landmark, pb::Landmark* out);
void ToProto(const server::SessionUpdate& update, pb::Update* out);
core::PoseEstimate FromProto(const pb::PoseEstimate& pose);
core::LandmarkEstimate FromProto(const pb::Landmark& landmark);

}  // namespace rsp::api

#endif  // RSP_SERVER_API_CONVERSION_H_
