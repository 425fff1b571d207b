#ifndef RSP_SERVER_API_UNARY_CALLS_H_
#define RSP_SERVER_API_UNARY_CALLS_H_

#include <memory>

#include "server/api/raw_calls.h"
#include "server/api/service_context.h"

// How a call runs. A unary RPC: authenticate, parse, handle, serialize. A handler is a plain
// function of the call, its request and its response; one that reads a single session gets the
// session found and the caller's read permission checked first.
namespace rsp::server {

template <typename Request, typename Response>
using UnaryHandler = grpc::Status (*)(const Call& call, const Request& request, Response* response);

template <typename Request, typename Response>
grpc::ServerUnaryReactor* Unary(const ServiceContext& service, grpc::CallbackServerContext* context,
                                const char* method, const grpc::ByteBuffer* request,
                                grpc::ByteBuffer* response,
                                UnaryHandler<Request, Response> handler) {
  Caller caller;
  grpc::Status status = service.access->Authenticate(*context, method, &caller);
  Request parsed;
  if (status.ok()) status = Parse(*request, "the request", &parsed);
  Response reply;
  if (status.ok()) status = handler(Call{service, *context, caller}, parsed, &reply);
  if (status.ok()) status = Serialize(reply, response);
  return FinishUnary(context, status);
}

template <typename F>
struct SessionReadTypes;
template <typename Q, typename R>
struct SessionReadTypes<grpc::Status (*)(const Call&, const Session&, const Q&, R*)> {
  using Request = Q;
  using Response = R;
};

// The UnaryHandler of `Read`, a read of the session that the request's session_id names.
template <auto Read>
grpc::Status ReadSession(const Call& call,
                         const typename SessionReadTypes<decltype(Read)>::Request& request,
                         typename SessionReadTypes<decltype(Read)>::Response* response) {
  std::shared_ptr<Session> session;
  const grpc::Status found = FindSession(call, Permission::kRead, request.session_id(), &session);
  return found.ok() ? Read(call, *session, request, response) : found;
}

// The opening of a streamed read of one session (Watch, ExportMap): authenticates the caller,
// parses the request and finds the session it names, with the caller's read permission.
template <typename Request>
grpc::Status OpenSessionRead(const ServiceContext& service, grpc::CallbackServerContext* context,
                             const char* method, const grpc::ByteBuffer& bytes, Request* request,
                             std::shared_ptr<Session>* session) {
  Caller caller;
  grpc::Status status = service.access->Authenticate(*context, method, &caller);
  if (status.ok()) status = Parse(bytes, "the request", request);
  if (status.ok()) {
    status = FindSession(Call{service, *context, caller}, Permission::kRead, request->session_id(),
                         session);
  }
  return status;
}

}  // namespace rsp::server

#endif  // RSP_SERVER_API_UNARY_CALLS_H_
