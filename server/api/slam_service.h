#ifndef RSP_SERVER_API_SLAM_SERVICE_H_
#define RSP_SERVER_API_SLAM_SERVICE_H_

#include <atomic>
#include <functional>
#include <memory>

#include "common/job_thread.h"
#include "proto/rsp/v1/rsp.grpc.pb.h"
#include "server/api/service_context.h"

namespace rsp::server {

// Every method on raw bytes (gRPC's generated raw-method wrappers), parsed here: a request that
// does not parse gets INVALID_ARGUMENT naming its type and, in a stream, its place, where
// gRPC's typed handlers answer UNIMPLEMENTED with no message (and end a stream with OK).
using RawSlamService = rsp::v1::SlamService::WithRawCallbackMethod_CreateSession<
    rsp::v1::SlamService::WithRawCallbackMethod_GetSession<
        rsp::v1::SlamService::WithRawCallbackMethod_ListSessions<
            rsp::v1::SlamService::WithRawCallbackMethod_DeleteSession<
                rsp::v1::SlamService::WithRawCallbackMethod_StreamSensors<
                    rsp::v1::SlamService::WithRawCallbackMethod_Watch<
                        rsp::v1::SlamService::WithRawCallbackMethod_GetMap<
                            rsp::v1::SlamService::WithRawCallbackMethod_GetPose<
                                rsp::v1::SlamService::WithRawCallbackMethod_GetStats<
                                    rsp::v1::SlamService::WithRawCallbackMethod_GetTrajectory<
                                        rsp::v1::SlamService::WithRawCallbackMethod_ExportMap<
                                            rsp::v1::SlamService::
                                                WithRawCallbackMethod_CreateSessionFromMap<
                                                    rsp::v1::SlamService::Service>>>>>>>>>>>>;

// The SlamService on gRPC's callback API, as a table: each RPC's handler lives in a file of its
// own (session_handlers, ingest_reactor, watch_reactor, session_creation, map_calls). The
// reactors only convert messages, hand inputs to a session's queue and take updates from a
// watcher's queue: no filter work runs on gRPC threads.
class SlamServiceImpl final : public RawSlamService {
 public:
  // Every call is authenticated and authorized by `access`.
  SlamServiceImpl(SessionRegistry* registry, const ServiceLimits& limits,
                  const AccessControl* access)
      : service_{registry, limits, access, &rate_buckets_} {}

  // From now on CreateSession answers UNAVAILABLE (the server is shutting down).
  void StopAccepting() { stopping_ = true; }

  using Bytes = grpc::ByteBuffer;
  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* context,
                                          const Bytes* request, Bytes* response) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* context, const Bytes* request,
                                       Bytes* response) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* context, const Bytes* request,
                                         Bytes* response) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* context,
                                          const Bytes* request, Bytes* response) override;
  grpc::ServerBidiReactor<Bytes, Bytes>* StreamSensors(
      grpc::CallbackServerContext* context) override;
  grpc::ServerWriteReactor<Bytes>* Watch(grpc::CallbackServerContext* context,
                                         const Bytes* request) override;
  grpc::ServerUnaryReactor* GetMap(grpc::CallbackServerContext* context, const Bytes* request,
                                   Bytes* response) override;
  grpc::ServerUnaryReactor* GetPose(grpc::CallbackServerContext* context, const Bytes* request,
                                    Bytes* response) override;
  grpc::ServerUnaryReactor* GetStats(grpc::CallbackServerContext* context, const Bytes* request,
                                     Bytes* response) override;
  grpc::ServerUnaryReactor* GetTrajectory(grpc::CallbackServerContext* context,
                                          const Bytes* request, Bytes* response) override;
  // Maps as files (map_calls.cc).
  grpc::ServerWriteReactor<Bytes>* ExportMap(grpc::CallbackServerContext* context,
                                             const Bytes* request) override;
  grpc::ServerReadReactor<Bytes>* CreateSessionFromMap(grpc::CallbackServerContext* context,
                                                       Bytes* response) override;

 private:
  using Context = grpc::CallbackServerContext;

  // Checks a CreateSessionRequest (its caller's permission, its session header) into options,
  // an initial pose and the team it hosts (null: one robot).
  grpc::Status CheckCreate(const Context& context, const Caller& caller,
                           const rsp::v1::CreateSessionRequest& request,
                           core::ValidPipelineOptions* options, core::PoseEstimate* initial,
                           std::shared_ptr<const core::TeamSetup>* team) const;
  // Builds a session on the builder thread, then calls `finish` there with the outcome (and
  // the session's description when built). `cancelled` says whether the caller gave up.
  // `stored` is what the data directory keeps (a StoredSession with the request and map file).
  struct Creation {
    Caller caller;  // The session's owner-to-be.
    std::shared_ptr<const rsp::v1::CreateSessionRequest> request;
    core::ValidPipelineOptions options;
    core::PoseEstimate initial;
    std::shared_ptr<const core::TeamSetup> team;  // Null: one robot.
    StartingMapPtr map;
    std::string stored;
    // Run first on the builder thread when set (decoding a map file): fills map and stored.
    std::function<grpc::Status(Creation*)> prepare;
  };
  void BuildSession(std::shared_ptr<Creation> creation, std::function<bool()> cancelled,
                    std::function<void(const grpc::Status&, const rsp::v1::Session*)> finish);

  // RESOURCE_EXHAUSTED when the caller already owns its quota of sessions (builder thread).
  grpc::Status CheckSessionQuota(const Caller& caller) const;

  RateBuckets rate_buckets_;  // Before service_, which points to it.
  const ServiceContext service_;
  std::atomic<bool> stopping_{false};
  common::JobThread builder_;  // Last: its jobs use the members above, and it joins first.
};

}  // namespace rsp::server

#endif  // RSP_SERVER_API_SLAM_SERVICE_H_
