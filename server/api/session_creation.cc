// CreateSession, and the building of every new session (CreateSessionFromMap's too) on the
// builder thread.
#include <spdlog/spdlog.h>

#include <atomic>

#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/rsp/storage/v1/storage.pb.h"
#include "server/api/raw_calls.h"
#include "server/api/session_conversion.h"
#include "server/api/slam_service.h"

namespace rsp::server {

using proto::FromProto;
using proto::ToGrpcStatus;

grpc::Status SlamServiceImpl::CheckSessionQuota(const Caller& caller) const {
  const int own_limit = caller.principal->max_sessions;  // -1: the server's.
  if (own_limit < 0 && service_.limits.max_sessions_per_principal <= 0) return grpc::Status::OK;
  const int limit = own_limit >= 0 ? own_limit : service_.limits.max_sessions_per_principal;
  int owned = 0;
  for (const auto& session : service_.registry->List())
    owned += session->owner() == caller.principal->name;
  if (owned < limit) return grpc::Status::OK;
  return {grpc::StatusCode::RESOURCE_EXHAUSTED,
          "principal '" + caller.principal->name + "' holds its maximum of " +
              std::to_string(limit) + " sessions (" +
              (own_limit >= 0 ? "its max_sessions" : "--max-sessions-per-principal") + ")"};
}

namespace {

// CreateSession's reactor: finished by the builder thread, which must know of a cancel.
class CreateSessionReactor : public grpc::ServerUnaryReactor {
 public:
  void OnCancel() override { cancelled_ = true; }
  void OnDone() override { delete this; }
  bool cancelled() const { return cancelled_; }

 private:
  std::atomic<bool> cancelled_{false};
};

}  // namespace

grpc::Status SlamServiceImpl::CheckCreate(const Context& context, const Caller& caller,
                                          const pb::CreateSessionRequest& request,
                                          core::ValidPipelineOptions* options,
                                          core::PoseEstimate* initial,
                                          std::shared_ptr<const core::TeamSetup>* team) const {
  if (stopping_) return {grpc::StatusCode::UNAVAILABLE, "server is stopping"};
  grpc::Status status =
      service_.access->Authorize(caller, Permission::kCreate, request.session_id());
  if (status.ok()) status = CheckRoute(RoutedSession(context), request.session_id());
  if (status.ok()) status = ToGrpcStatus(FromProto(request.config(), options));
  if (status.ok()) status = ToGrpcStatus(FromProto(request, initial));
  if (status.ok()) status = ToGrpcStatus(TeamFromProto(request, team));
  return status;
}

void SlamServiceImpl::BuildSession(
    std::shared_ptr<Creation> creation, std::function<bool()> cancelled,
    std::function<void(const grpc::Status&, const pb::Session*)> finish) {
  builder_.Post([this, creation, cancelled, answer = std::move(finish)] {
    // Every creation's outcome is audited.
    auto finish = [&](const grpc::Status& status, const pb::Session* session) {
      service_.access->Audit(creation->caller, creation->request->session_id(), status);
      answer(status, session);
    };
    if (stopping_) {
      finish({grpc::StatusCode::UNAVAILABLE, "server is stopping"}, nullptr);
      return;
    }
    // Creations run one at a time here, so the count cannot change before the session exists.
    if (const grpc::Status quota = CheckSessionQuota(creation->caller); !quota.ok()) {
      finish(quota, nullptr);
      return;
    }
    if (creation->prepare) {
      if (const grpc::Status prepared = creation->prepare(creation.get()); !prepared.ok()) {
        finish(prepared, nullptr);
        return;
      }
    }
    std::shared_ptr<server::Session> session;
    const core::Status created = service_.registry->Create(
        creation->request->session_id(), creation->options, creation->initial, &session,
        {creation->stored, creation->map, creation->caller.principal->name, creation->team});
    if (!created.ok()) {
      finish(ToGrpcStatus(created), nullptr);
      return;
    }
    if (cancelled()) {  // The caller gave up: nobody would know of this session.
      service_.registry->Delete(session->id());
      spdlog::info("session '{}' built after its creation was cancelled: deleted", session->id());
      finish(grpc::Status::CANCELLED, nullptr);
      return;
    }
    const core::StartingMap* map = session->starting_map();
    spdlog::info("session '{}' created ({}{} sessions, {} MiB of memory reserved)", session->id(),
                 map ? std::string(core::MapModeName(map->mode)) + " on a map of " +
                           std::to_string(map->landmarks.size()) + " landmarks; "
                     : std::string(),
                 service_.registry->List().size(),
                 service_.registry->reserved_memory_bytes() >> 20);
    pb::Session reply;
    Describe(*session, &reply);
    finish(grpc::Status::OK, &reply);
  });
}

grpc::ServerUnaryReactor* SlamServiceImpl::CreateSession(Context* context, const Bytes* request,
                                                         Bytes* response) {
  auto* reactor = new CreateSessionReactor();
  auto creation = std::make_shared<Creation>();
  auto request_message = std::make_shared<pb::CreateSessionRequest>();
  grpc::Status status = service_.access->Authenticate(*context, "CreateSession", &creation->caller);
  if (!status.ok()) {
    reactor->Finish(status);
    return reactor;
  }
  status = Parse(*request, "the request", request_message.get());
  if (status.ok()) {
    status = CheckCreate(*context, creation->caller, *request_message, &creation->options,
                         &creation->initial, &creation->team);
  }
  if (status.ok() && (request_message->mode() == pb::SESSION_MODE_LOCALIZATION ||
                      request_message->mode() == pb::SESSION_MODE_CONTINUE)) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              "mode " + pb::SessionMode_Name(request_message->mode()) +
                  " starts from a saved map: use CreateSessionFromMap"};
  }
  if (status.ok() && request_message->relocalize()) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              "relocalize is for LOCALIZATION sessions (CreateSessionFromMap)"};
  }
  if (!status.ok()) {
    if (status.error_code() != grpc::StatusCode::PERMISSION_DENIED) {  // Audited already.
      service_.access->Audit(creation->caller, request_message->session_id(), status);
    }
    reactor->Finish(status);
    return reactor;
  }
  storage::v1::StoredSession stored;
  *stored.mutable_request() = *request_message;
  stored.set_owner(creation->caller.principal->name);
  creation->stored = stored.SerializeAsString();
  creation->request = std::move(request_message);
  // Built on the builder thread; the reply goes from there.
  BuildSession(
      creation, [reactor] { return reactor->cancelled(); },
      [reactor, response](const grpc::Status& status, const pb::Session* session) {
        reactor->Finish(status.ok() ? Serialize(*session, response) : status);
      });
  return reactor;
}

}  // namespace rsp::server
