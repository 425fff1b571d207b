#ifndef RSP_SERVER_API_SLAM_SERVICE_H_
#define RSP_SERVER_API_SLAM_SERVICE_H_

#include <atomic>

#include "proto/rsp/v1/rsp.grpc.pb.h"
#include "server/session/session_registry.h"

namespace rsp::server::api {

// The SlamService on gRPC's callback API. Its reactors only convert messages, hand inputs to a
// session's queue and take updates from a watcher's queue: no filter work runs on gRPC threads.
class SlamServiceImpl final : public rsp::v1::SlamService::CallbackService {
 public:
  // Sensor messages over max_message_bytes are rejected one by one with RESOURCE_EXHAUSTED.
  SlamServiceImpl(server::SessionRegistry* registry, size_t max_message_bytes)
      : registry_(registry), max_message_bytes_(max_message_bytes) {}

  // From now on CreateSession answers UNAVAILABLE (the server is shutting down).
  void StopAccepting() { stopping_ = true; }

  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* context,
                                          const rsp::v1::CreateSessionRequest* request,
                                          rsp::v1::Session* response) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* context,
                                       const rsp::v1::GetSessionRequest* request,
                                       rsp::v1::Session* response) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* context,
                                         const rsp::v1::ListSessionsRequest* request,
                                         rsp::v1::ListSessionsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* context,
                                          const rsp::v1::DeleteSessionRequest* request,
                                          rsp::v1::DeleteSessionResponse* response) override;
  grpc::ServerBidiReactor<rsp::v1::SensorMessage, rsp::v1::StreamAck>* StreamSensors(
      grpc::CallbackServerContext* context) override;
  grpc::ServerWriteReactor<rsp::v1::Update>* Watch(grpc::CallbackServerContext* context,
                                                   const rsp::v1::WatchRequest* request) override;
  grpc::ServerUnaryReactor* GetMap(grpc::CallbackServerContext* context,
                                   const rsp::v1::GetMapRequest* request,
                                   rsp::v1::MapResponse* response) override;
  grpc::ServerUnaryReactor* GetPose(grpc::CallbackServerContext* context,
                                    const rsp::v1::GetPoseRequest* request,
                                    rsp::v1::PoseResponse* response) override;
  grpc::ServerUnaryReactor* GetStats(grpc::CallbackServerContext* context,
                                     const rsp::v1::GetStatsRequest* request,
                                     rsp::v1::StatsResponse* response) override;
  grpc::ServerUnaryReactor* GetTrajectory(grpc::CallbackServerContext* context,
                                          const rsp::v1::GetTrajectoryRequest* request,
                                          rsp::v1::TrajectoryResponse* response) override;

 private:
  // The session named by a request, or NOT_FOUND (INVALID_ARGUMENT when the call's session
  // header names another session).
  grpc::Status FindSession(const grpc::CallbackServerContext& context, const std::string& id,
                           std::shared_ptr<server::Session>* session) const;

  server::SessionRegistry* registry_;
  const size_t max_message_bytes_;
  std::atomic<bool> stopping_{false};
};

}  // namespace rsp::server::api

#endif  // RSP_SERVER_API_SLAM_SERVICE_H_
