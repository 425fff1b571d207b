#include "server/security/access_control.h"

#include <grpc/grpc_security_constants.h>
#include <grpcpp/security/auth_context.h>
#include <spdlog/spdlog.h>

#include "core/common/enum_names.h"

namespace rsp::server {
namespace {

const Principal& Anonymous() {
  static const Principal anonymous = [] {
    Principal principal;
    principal.admin = true;
    return principal;
  }();
  return anonymous;
}

const char* PermissionName(Permission permission) {
  static constexpr core::EnumName<Permission> kNames[] = {{Permission::kCreate, "create sessions"},
                                                          {Permission::kRead, "read"},
                                                          {Permission::kStream, "stream into"},
                                                          {Permission::kDelete, "delete"}};
  return core::NameOf(kNames, permission, "use");
}

bool Allowed(const Principal& principal, Permission permission, const std::string& session_id,
             const std::string& owner) {
  if (principal.admin) return true;
  const bool owns = !owner.empty() && owner == principal.name;
  switch (permission) {
    case Permission::kCreate:
      return principal.writer;
    case Permission::kRead:
      return principal.MayRead(session_id, owner);
    case Permission::kStream:
    case Permission::kDelete:
      return principal.writer && owns;
  }
  return false;
}

}  // namespace

AccessControl::AccessControl(std::optional<Principals> principals,
                             std::shared_ptr<spdlog::logger> audit)
    : principals_(std::move(principals)), audit_(std::move(audit)) {}

grpc::Status AccessControl::Authenticate(const grpc::ServerContextBase& context, const char* method,
                                         Caller* caller) const {
  caller->method = method;
  caller->peer = context.peer();
  if (!principals_) {
    caller->principal = &Anonymous();
    return grpc::Status::OK;
  }
  grpc::Status status;
  const auto& metadata = context.client_metadata();
  if (const auto found = metadata.find("authorization"); found != metadata.end()) {
    const std::string value(found->second.data(), found->second.size());
    constexpr std::string_view kBearer = "Bearer ";
    if (value.compare(0, kBearer.size(), kBearer) != 0 || value.size() == kBearer.size()) {
      status = {grpc::StatusCode::UNAUTHENTICATED,
                "the authorization metadata must be 'Bearer TOKEN'"};
    } else if (!(caller->principal = principals_->ByToken(value.substr(kBearer.size())))) {
      status = {grpc::StatusCode::UNAUTHENTICATED, "the bearer token is not known to this server"};
    }
  } else if (const auto auth = context.auth_context(); auth && auth->IsPeerAuthenticated()) {
    for (const auto& name : auth->FindPropertyValues(GRPC_X509_CN_PROPERTY_NAME)) {
      caller->principal = principals_->ByCertificateName(std::string(name.data(), name.size()));
      if (caller->principal) break;
    }
    if (!caller->principal) {
      status = {grpc::StatusCode::UNAUTHENTICATED,
                "the client certificate's subject names no principal of this server"};
    }
  } else {
    status = {grpc::StatusCode::UNAUTHENTICATED,
              "no credentials: send 'authorization: Bearer TOKEN' or a client certificate"};
  }
  if (!status.ok()) Audit(*caller, "", status);
  return status;
}

bool AccessControl::Permits(const Caller& caller, Permission permission,
                            const std::string& session_id, const std::string& owner) const {
  return Allowed(*caller.principal, permission, session_id, owner);
}

grpc::Status AccessControl::Authorize(const Caller& caller, Permission permission,
                                      const std::string& session_id,
                                      const std::string& owner) const {
  if (Permits(caller, permission, session_id, owner)) return grpc::Status::OK;
  std::string message =
      "principal '" + caller.principal->name + "' may not " + PermissionName(permission);
  if (permission != Permission::kCreate) message += " session '" + session_id + "'";
  const grpc::Status denied(grpc::StatusCode::PERMISSION_DENIED, message);
  Audit(caller, session_id, denied);
  return denied;
}

void AccessControl::Audit(const Caller& caller, const std::string& session_id,
                          const grpc::Status& outcome) const {
  static constexpr const char* kCodes[] = {"OK",
                                           "CANCELLED",
                                           "UNKNOWN",
                                           "INVALID_ARGUMENT",
                                           "DEADLINE_EXCEEDED",
                                           "NOT_FOUND",
                                           "ALREADY_EXISTS",
                                           "PERMISSION_DENIED",
                                           "RESOURCE_EXHAUSTED",
                                           "FAILED_PRECONDITION",
                                           "ABORTED",
                                           "OUT_OF_RANGE",
                                           "UNIMPLEMENTED",
                                           "INTERNAL",
                                           "UNAVAILABLE",
                                           "DATA_LOSS",
                                           "UNAUTHENTICATED"};
  const int code = outcome.error_code();
  const char* name = code >= 0 && code <= 16 ? kCodes[code] : "UNKNOWN";
  const std::string who = caller.principal ? caller.principal->name : std::string();
  auto& log = audit_ ? *audit_ : *spdlog::default_logger();
  log.info("audit principal='{}' peer={} method={} session='{}' outcome={}{}{}", who, caller.peer,
           caller.method, session_id, name, outcome.ok() ? "" : ": ", outcome.error_message());
}

}  // namespace rsp::server
