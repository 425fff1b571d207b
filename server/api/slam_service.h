#ifndef RSP_SERVER_API_SLAM_SERVICE_H_
#define RSP_SERVER_API_SLAM_SERVICE_H_

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

#include "proto/rsp/v1/rsp.grpc.pb.h"
#include "server/security/access_control.h"
#include "server/session/session_registry.h"

namespace rsp::server::api {

// What the service allows each caller: 0 means no limit. A principal's own max_sessions and
// max_messages_per_second (principals file) override the server's.
struct ServiceLimits {
  size_t max_message_bytes = 4 << 20;  // Larger sensor messages are rejected one by one.
  int max_sessions_per_principal = 0;
  int max_streams_per_session = 0;     // Open at once.
  double max_messages_per_second = 0;  // Per stream, with a burst of one second's worth.
};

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

// Runs jobs one after another on its own thread: sessions are built there, so that allocating
// a large filter never holds a gRPC thread.
class JobThread {
 public:
  JobThread();
  ~JobThread();
  void Post(std::function<void()> job);

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::function<void()>> jobs_;
  bool stopping_ = false;
  std::thread thread_;  // Last: started once the rest is ready.
};

// The SlamService on gRPC's callback API. Its reactors only convert messages, hand inputs to a
// session's queue and take updates from a watcher's queue: no filter work runs on gRPC threads.
class SlamServiceImpl final : public RawSlamService {
 public:
  // Every call is authenticated and authorized by `access`.
  SlamServiceImpl(server::SessionRegistry* registry, const ServiceLimits& limits,
                  const security::AccessControl* access)
      : registry_(registry), limits_(limits), access_(access) {}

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
  using Caller = security::Caller;
  // A unary method on typed messages: authenticates the caller, parses the request, runs
  // `handler`, serializes the reply.
  template <typename Request, typename Response>
  grpc::ServerUnaryReactor* Unary(Context* context, const char* method, const Bytes* request,
                                  Bytes* response,
                                  grpc::Status (SlamServiceImpl::*handler)(
                                      const Context&, const Caller&, const Request&, Response*));
  grpc::Status DoGetSession(const Context& context, const Caller& caller,
                            const rsp::v1::GetSessionRequest& request, rsp::v1::Session* response);
  grpc::Status DoListSessions(const Context& context, const Caller& caller,
                              const rsp::v1::ListSessionsRequest& request,
                              rsp::v1::ListSessionsResponse* response);
  grpc::Status DoDeleteSession(const Context& context, const Caller& caller,
                               const rsp::v1::DeleteSessionRequest& request,
                               rsp::v1::DeleteSessionResponse* response);
  grpc::Status DoGetMap(const Context& context, const Caller& caller,
                        const rsp::v1::GetMapRequest& request, rsp::v1::MapResponse* response);
  grpc::Status DoGetPose(const Context& context, const Caller& caller,
                         const rsp::v1::GetPoseRequest& request, rsp::v1::PoseResponse* response);
  grpc::Status DoGetStats(const Context& context, const Caller& caller,
                          const rsp::v1::GetStatsRequest& request,
                          rsp::v1::StatsResponse* response);
  grpc::Status DoGetTrajectory(const Context& context, const Caller& caller,
                               const rsp::v1::GetTrajectoryRequest& request,
                               rsp::v1::TrajectoryResponse* response);

  // Checks a CreateSessionRequest (its caller's permission, its session header) into options
  // and an initial pose.
  grpc::Status CheckCreate(const Context& context, const Caller& caller,
                           const rsp::v1::CreateSessionRequest& request,
                           core::PipelineOptions* options, core::PoseEstimate* initial) const;
  // Builds a session on the builder thread, then calls `finish` there with the outcome (and
  // the session's description when built). `cancelled` says whether the caller gave up.
  // `stored` is what the data directory keeps (a StoredSession with the request and map file).
  struct Creation {
    Caller caller;  // The session's owner-to-be.
    std::shared_ptr<const rsp::v1::CreateSessionRequest> request;
    core::PipelineOptions options;
    core::PoseEstimate initial;
    server::StartingMapPtr map;
    std::string stored;
    // Run first on the builder thread when set (decoding a map file): fills map and stored.
    std::function<grpc::Status(Creation*)> prepare;
  };
  void BuildSession(std::shared_ptr<Creation> creation, std::function<bool()> cancelled,
                    std::function<void(const grpc::Status&, const rsp::v1::Session*)> finish);

  // The session named by a request if the caller has `permission` on it: NOT_FOUND,
  // PERMISSION_DENIED, or INVALID_ARGUMENT when the call's session header names another session.
  grpc::Status FindSession(const grpc::CallbackServerContext& context, const Caller& caller,
                           security::Permission permission, const std::string& id,
                           std::shared_ptr<server::Session>* session) const;
  // RESOURCE_EXHAUSTED when the caller already owns its quota of sessions (builder thread).
  grpc::Status CheckSessionQuota(const Caller& caller) const;

  server::SessionRegistry* registry_;
  const ServiceLimits limits_;
  const security::AccessControl* access_;
  std::atomic<bool> stopping_{false};
  JobThread builder_;  // Last: its jobs use the members above, and it joins first.
};

}  // namespace rsp::server::api

#endif  // RSP_SERVER_API_SLAM_SERVICE_H_
