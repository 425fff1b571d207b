#include "server/api/slam_service.h"

#include <spdlog/spdlog.h>

#include <cmath>

#include "proto/conversion.h"
#include "server/api/ingest_reactor.h"
#include "server/api/session_handlers.h"
#include "server/api/unary_calls.h"
#include "server/api/watch_reactor.h"

namespace rsp::server {

// The unary RPCs: each a handler of session_handlers.h.

grpc::ServerUnaryReactor* SlamServiceImpl::GetSession(Context* context, const Bytes* request,
                                                      Bytes* response) {
  return Unary(service_, context, "GetSession", request, response,
               &ReadSession<&server::GetSession>);
}

grpc::ServerUnaryReactor* SlamServiceImpl::ListSessions(Context* context, const Bytes* request,
                                                        Bytes* response) {
  return Unary(service_, context, "ListSessions", request, response, &server::ListSessions);
}

grpc::ServerUnaryReactor* SlamServiceImpl::DeleteSession(Context* context, const Bytes* request,
                                                         Bytes* response) {
  return Unary(service_, context, "DeleteSession", request, response, &server::DeleteSession);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetMap(Context* context, const Bytes* request,
                                                  Bytes* response) {
  return Unary(service_, context, "GetMap", request, response, &ReadSession<&server::GetMap>);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetPose(Context* context, const Bytes* request,
                                                   Bytes* response) {
  return Unary(service_, context, "GetPose", request, response, &ReadSession<&server::GetPose>);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetStats(Context* context, const Bytes* request,
                                                    Bytes* response) {
  return Unary(service_, context, "GetStats", request, response, &ReadSession<&server::GetStats>);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetTrajectory(Context* context, const Bytes* request,
                                                         Bytes* response) {
  return Unary(service_, context, "GetTrajectory", request, response,
               &ReadSession<&server::GetTrajectory>);
}

// The streams: a reactor each (ingest_reactor.h, watch_reactor.h).

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* SlamServiceImpl::StreamSensors(
    Context* context) {
  Caller caller;
  const grpc::Status status = service_.access->Authenticate(*context, "StreamSensors", &caller);
  if (!status.ok()) return RefuseIngest(status);
  return StartIngest(service_, std::move(caller), RoutedSession(*context));
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* SlamServiceImpl::Watch(Context* context,
                                                                   const Bytes* bytes) {
  Caller caller;
  grpc::Status status = service_.access->Authenticate(*context, "Watch", &caller);
  pb::WatchRequest request;
  if (status.ok()) status = Parse(*bytes, "the request", &request);
  std::shared_ptr<Session> session;
  if (status.ok()) {
    status = FindSession(Call{service_, *context, caller}, Permission::kRead, request.session_id(),
                         &session);
  }
  const double rate = request.max_pose_rate_hz();
  const double update_rate = request.max_update_rate_hz();
  if (status.ok() && (!std::isfinite(rate) || rate < 0.0)) {
    status = {grpc::StatusCode::INVALID_ARGUMENT, "max_pose_rate_hz must be >= 0 (0: every step)"};
  }
  if (status.ok() && !(update_rate >= 0.0 && update_rate <= proto::kMaxWatchUpdateRateHz)) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              fmt::format("max_update_rate_hz must be in [0, {}] (0: no limit), got {}",
                          proto::kMaxWatchUpdateRateHz, update_rate)};
  }
  if (!status.ok()) return RefuseWatch(status);
  WatchOptions options;
  options.min_pose_interval_s = rate > 0.0 ? 1.0 / rate : 0.0;
  options.max_update_rate_hz = update_rate;
  options.every_pose = request.every_pose();
  options.max_message_bytes = service_.limits.max_message_bytes;
  return StartWatch(std::move(session), options);
}

}  // namespace rsp::server
