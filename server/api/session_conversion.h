#ifndef RSP_SERVER_API_SESSION_CONVERSION_H_
#define RSP_SERVER_API_SESSION_CONVERSION_H_

#include <string>
#include <vector>

#include "core/pipeline/slam_pipeline.h"
#include "proto/conversion.h"
#include "proto/rsp/v1/rsp.pb.h"
#include "server/session/session.h"
#include "server/session/session_types.h"

// The server's own conversions: sensor messages into session inputs, session updates out.
// Everything a client shares lives in proto/conversion.h.
namespace rsp::server {

namespace pb = ::rsp::v1;

// A sensor message (not `open`) of stream `stream_id`. Observations without a covariance get
// the configured observation noise.
core::Status FromProto(const pb::SensorMessage& message, const std::string& stream_id,
                       const core::PipelineOptions& options, SensorInput* input);

using proto::kMaxBatchInputs;

// INVALID_ARGUMENT unless the batch message holds 1 to kMaxBatchInputs inputs.
core::Status CheckBatchSize(const pb::SensorMessage& message);

// A batch message's inputs (SensorMessage.batch), numbered on from its sequence, each as the
// message it stands for alone (its sequence and the batch's robot_id set): that message's bytes
// are its digest and, with `keep_wire`, its journal record, so a batch and its inputs sent one
// by one are the same stream. An input that is wrong alone is rejected alone
// (SensorInput::rejected); CheckBatchSize's error for the batch as a whole.
core::Status BatchFromProto(const pb::SensorMessage& message, const std::string& stream_id,
                            const core::PipelineOptions& options, bool keep_wire,
                            std::vector<SensorInput>* inputs);

// CreateSessionRequest.team as the robots a session hosts, null when unset. INVALID_ARGUMENT
// when initial_pose or initial_covariance is given beside it (each robot has its own), for a
// session from a map, or for a malformed team.
core::Status TeamFromProto(const pb::CreateSessionRequest& request,
                           std::shared_ptr<const core::TeamSetup>* team);

void ToProto(const SessionUpdate& update, pb::Update* out);

// A session as GetSession, ListSessions and CreateSession describe it.
void Describe(const Session& session, pb::Session* out);

// GetStats' answer: counts, the stages' times with their histograms, health and calibration.
void ToProto(const SessionStats& stats, pb::StatsResponse* out);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_SESSION_CONVERSION_H_
