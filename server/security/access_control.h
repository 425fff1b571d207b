#ifndef RSP_SERVER_SECURITY_ACCESS_CONTROL_H_
#define RSP_SERVER_SECURITY_ACCESS_CONTROL_H_

#include <grpcpp/server_context.h>
#include <spdlog/logger.h>

#include <memory>
#include <optional>
#include <string>

#include "server/security/principals.h"

namespace rsp::server {

// What a call wants to do with a session.
enum class Permission {
  kCreate,  // A new session (writer).
  kRead,    // Get*, ListSessions' entries, Watch, ExportMap.
  kStream,  // StreamSensors (the session's owner).
  kDelete,  // The session's owner.
};

// The authenticated caller of one call.
struct Caller {
  const Principal* principal = nullptr;
  const char* method = "";
  std::string peer;
};

// Per-call authentication and authorization, and the audit log. Every service method
// authenticates its caller here once, and asks here before touching a session; each create,
// delete and denied call leaves one audit line (principal, peer, method, session, outcome).
// Without principals the server does not authenticate: every caller is an anonymous admin
// (a loopback or --insecure server).
class AccessControl {
 public:
  // `audit`: where audit lines go (null: the default logger).
  AccessControl(std::optional<Principals> principals, std::shared_ptr<spdlog::logger> audit);

  bool authenticates() const { return principals_.has_value(); }

  // The principal of a bearer token ("authorization: Bearer TOKEN") or, without one, of the
  // verified client certificate's subject common name. UNAUTHENTICATED otherwise (audited).
  grpc::Status Authenticate(const grpc::ServerContextBase& context, const char* method,
                            Caller* caller) const;

  // Whether the caller has `permission` on a session, without a word in the audit log.
  bool Permits(const Caller& caller, Permission permission, const std::string& session_id,
               const std::string& owner) const;

  // OK, or PERMISSION_DENIED naming the principal, the permission and the session (audited).
  // `owner`: the session's owner (unused for kCreate).
  grpc::Status Authorize(const Caller& caller, Permission permission, const std::string& session_id,
                         const std::string& owner = "") const;

  // One audit line for a call's outcome.
  void Audit(const Caller& caller, const std::string& session_id,
             const grpc::Status& outcome) const;

 private:
  std::optional<Principals> principals_;
  std::shared_ptr<spdlog::logger> audit_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SECURITY_ACCESS_CONTROL_H_
