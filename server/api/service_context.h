#ifndef RSP_SERVER_API_SERVICE_CONTEXT_H_
#define RSP_SERVER_API_SERVICE_CONTEXT_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "server/api/rate_buckets.h"
#include "server/security/access_control.h"
#include "server/session/session_registry.h"

// What every handler of the service shares: the sessions, the limits and who may call, and
// one call's own context.
namespace rsp::server {

// What the service allows each caller: 0 means no limit. A principal's own max_sessions and
// max_messages_per_second (principals file) override the server's.
struct ServiceLimits {
  size_t max_message_bytes = 4 << 20;  // Larger sensor messages are rejected one by one.
  int max_sessions_per_principal = 0;
  int max_streams_per_session = 0;  // Open at once.
  // Into one session from one principal, all its streams together, with a burst of one
  // second's worth (RateBuckets).
  double max_messages_per_second = 0;
};

struct ServiceContext {
  SessionRegistry* registry;
  ServiceLimits limits;
  const AccessControl* access;  // Authenticates and authorizes every call.
  RateBuckets* rate_buckets;    // The ingest rate limit's state.
};

// One authenticated call.
struct Call {
  const ServiceContext& service;
  const grpc::CallbackServerContext& context;
  const Caller& caller;
};

// NOT_FOUND for a session `registry` does not hold; UNAVAILABLE once the server is stopping.
grpc::Status NoSession(const SessionRegistry& registry, const std::string& id);

// The session named by a request if the caller has `permission` on it: NOT_FOUND,
// PERMISSION_DENIED, or INVALID_ARGUMENT when the call's session header names another session.
grpc::Status FindSession(const Call& call, Permission permission, const std::string& id,
                         std::shared_ptr<Session>* session);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_SERVICE_CONTEXT_H_
