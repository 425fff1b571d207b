#ifndef RSP_SERVER_API_SESSION_HANDLERS_H_
#define RSP_SERVER_API_SESSION_HANDLERS_H_

#include "proto/rsp/v1/rsp.pb.h"
#include "server/api/service_context.h"

// The unary RPCs on existing sessions (CreateSession is in session_creation.cc). Reads of one
// session take it found and checked (unary_calls.h, ReadSession).
namespace rsp::server {

namespace pb = ::rsp::v1;

grpc::Status GetSession(const Call& call, const Session& session,
                        const pb::GetSessionRequest& request, pb::Session* response);
grpc::Status GetMap(const Call& call, const Session& session, const pb::GetMapRequest& request,
                    pb::MapResponse* response);
grpc::Status GetPose(const Call& call, const Session& session, const pb::GetPoseRequest& request,
                     pb::PoseResponse* response);
grpc::Status GetStats(const Call& call, const Session& session, const pb::GetStatsRequest& request,
                      pb::StatsResponse* response);
grpc::Status GetTrajectory(const Call& call, const Session& session,
                           const pb::GetTrajectoryRequest& request,
                           pb::TrajectoryResponse* response);

// Only the sessions the caller may read.
grpc::Status ListSessions(const Call& call, const pb::ListSessionsRequest& request,
                          pb::ListSessionsResponse* response);
// Audited, whatever the outcome.
grpc::Status DeleteSession(const Call& call, const pb::DeleteSessionRequest& request,
                           pb::DeleteSessionResponse* response);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_SESSION_HANDLERS_H_
