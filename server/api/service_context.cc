#include "server/api/service_context.h"

#include "proto/conversion.h"
#include "server/api/raw_calls.h"

namespace rsp::server {

grpc::Status NoSession(const SessionRegistry& registry, const std::string& id) {
  if (registry.closed()) {
    return {grpc::StatusCode::UNAVAILABLE,
            "the server is stopping: session '" + id + "' is not served here any more"};
  }
  return {grpc::StatusCode::NOT_FOUND, "no session '" + id + "'"};
}

grpc::Status FindSession(const Call& call, Permission permission, const std::string& id,
                         std::shared_ptr<Session>* session) {
  if (const core::Status valid = SessionRegistry::CheckId(id); !valid.ok()) {
    return proto::ToGrpcStatus(valid);
  }
  const grpc::Status route = CheckRoute(RoutedSession(call.context), id);
  if (!route.ok()) return route;
  *session = call.service.registry->Find(id);
  if (!*session) return NoSession(*call.service.registry, id);
  const grpc::Status allowed =
      call.service.access->Authorize(call.caller, permission, id, (*session)->owner());
  if (!allowed.ok()) session->reset();
  return allowed;
}

}  // namespace rsp::server
