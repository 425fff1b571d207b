#ifndef RSP_SERVER_API_INGEST_REACTOR_H_
#define RSP_SERVER_API_INGEST_REACTOR_H_

#include <grpcpp/grpcpp.h>

#include <string>

#include "server/api/service_context.h"

namespace rsp::server {

// StreamSensors' reactor for an authenticated caller: reads the stream's `open`, then hands
// each input to the session's queue and writes coalesced acks. `routed` is the call's session
// header ("" if none).
grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StartIngest(
    const ServiceContext& service, Caller caller, std::string routed);

// A StreamSensors call refused before it started (authentication).
grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* RefuseIngest(grpc::Status status);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_INGEST_REACTOR_H_
