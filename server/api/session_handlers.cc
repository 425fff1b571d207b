#include "server/api/session_handlers.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "proto/conversion.h"
#include "server/api/landmark_budget.h"
#include "server/api/raw_calls.h"
#include "server/api/session_conversion.h"

namespace rsp::server {

using proto::ToGrpcStatus;
using proto::ToProto;

namespace {

// The fields GetMap and GetPose share, from the last published estimate.
template <typename Response>
void DescribeEstimate(double robot_time, const core::PoseEstimate& pose, uint64_t applied,
                      Response* response) {
  response->set_robot_time(robot_time);
  response->set_applied_messages(applied);
  ToProto(pose, response->mutable_pose());
}

}  // namespace

grpc::Status GetSession(const Call&, const Session& session, const pb::GetSessionRequest&,
                        pb::Session* response) {
  Describe(session, response);
  return grpc::Status::OK;
}

grpc::Status GetMap(const Call& call, const Session& session, const pb::GetMapRequest& request,
                    pb::MapResponse* response) {
  const SessionSnapshot snapshot = session.Snapshot();
  DescribeEstimate(snapshot.estimate.time, snapshot.estimate.pose, snapshot.applied_messages,
                   response);
  const auto& landmarks = snapshot.estimate.landmarks;
  const size_t total = landmarks.size();
  const size_t from = std::min<size_t>(request.from_index(), total);
  const size_t wanted = request.max_landmarks() == 0 ? total : request.max_landmarks();
  LandmarkBudget budget(call.service.limits.max_message_bytes);
  for (size_t k = from; k < total && k - from < wanted; ++k) {
    pb::Landmark out;
    ToProto(landmarks[k], &out);
    if (!budget.Take(out)) break;  // The rest on the next page.
    *response->add_landmarks() = std::move(out);
  }
  response->set_total_landmarks(static_cast<uint32_t>(total));
  response->set_first_index(static_cast<uint32_t>(from));
  return grpc::Status::OK;
}

grpc::Status GetPose(const Call&, const Session& session, const pb::GetPoseRequest& request,
                     pb::PoseResponse* response) {
  const SessionSummary summary = session.Summary();
  const size_t robots = std::max<size_t>(1, summary.robots.size());
  if (request.robot_id() >= robots) {
    return {grpc::StatusCode::INVALID_ARGUMENT,
            "robot_id " + std::to_string(request.robot_id()) + ": session '" + session.id() +
                "' estimates " + std::to_string(robots) + " robot(s), ids from 0"};
  }
  if (summary.robots.empty()) {
    DescribeEstimate(summary.robot_time, summary.pose, summary.applied_messages, response);
    return grpc::Status::OK;
  }
  const RobotState& robot = summary.robots[request.robot_id()];
  DescribeEstimate(robot.robot_time, robot.pose, summary.applied_messages, response);
  response->set_robot_id(request.robot_id());
  response->set_own_frame(robot.own_frame);
  return grpc::Status::OK;
}

grpc::Status GetStats(const Call&, const Session& session, const pb::GetStatsRequest&,
                      pb::StatsResponse* response) {
  ToProto(session.Stats(), response);
  return grpc::Status::OK;
}

grpc::Status GetTrajectory(const Call&, const Session& session,
                           const pb::GetTrajectoryRequest& request,
                           pb::TrajectoryResponse* response) {
  constexpr int kMaxPage = 20000;  // About 1 MB: well inside the message size limit.
  if (request.max_poses() < 0) {
    return {grpc::StatusCode::INVALID_ARGUMENT,
            "max_poses must be >= 0, got " + std::to_string(request.max_poses())};
  }
  const int page_size =
      request.max_poses() == 0 ? kMaxPage : std::min(request.max_poses(), kMaxPage);
  constexpr size_t kMaxScanned = 200000;  // Poses a filtered page looks at, at most.
  const TrajectoryPage page =
      request.has_robot_id()
          ? session.Trajectory(request.from_index(), static_cast<size_t>(page_size),
                               static_cast<int>(request.robot_id()), kMaxScanned)
          : session.Trajectory(request.from_index(), static_cast<size_t>(page_size));
  response->set_first_index(page.first_index);
  response->set_next_index(page.next_index);
  response->set_oldest_index(page.oldest_index);
  response->set_total(page.total);
  for (const auto& pose : page.poses) {
    auto* out = response->add_poses();
    out->set_robot_time(pose.robot_time);
    ToProto(pose.pose, out->mutable_pose());
    out->set_robot_id(static_cast<uint32_t>(pose.robot_id));
  }
  return grpc::Status::OK;
}

grpc::Status ListSessions(const Call& call, const pb::ListSessionsRequest&,
                          pb::ListSessionsResponse* response) {
  for (const auto& session : call.service.registry->List()) {
    if (call.service.access->Permits(call.caller, Permission::kRead, session->id(),
                                     session->owner())) {
      Describe(*session, response->add_sessions());
    }
  }
  if (call.caller.principal->admin) {
    for (const auto& quarantined : call.service.registry->ListQuarantined()) {
      auto* out = response->add_quarantined();
      out->set_session_id(quarantined.session_id);
      out->set_folder(quarantined.folder);
      out->set_reason(quarantined.reason);
    }
  }
  return grpc::Status::OK;
}

grpc::Status DeleteSession(const Call& call, const pb::DeleteSessionRequest& request,
                           pb::DeleteSessionResponse*) {
  std::shared_ptr<Session> session;
  grpc::Status status = FindSession(call, Permission::kDelete, request.session_id(), &session);
  if (status.error_code() == grpc::StatusCode::PERMISSION_DENIED) return status;  // Audited.
  // Closing joins the session's worker after it drains its queue: bounded by the queue size.
  if (status.ok()) status = ToGrpcStatus(call.service.registry->Delete(request.session_id()));
  call.service.access->Audit(call.caller, request.session_id(), status);
  if (status.ok()) spdlog::info("session '{}' deleted", request.session_id());
  return status;
}

}  // namespace rsp::server
