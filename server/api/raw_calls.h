#ifndef RSP_SERVER_API_RAW_CALLS_H_
#define RSP_SERVER_API_RAW_CALLS_H_

#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/codegen/proto_utils.h>
#include <grpcpp/support/proto_buffer_reader.h>

#include <string>
#include <vector>

#include "proto/session_header.h"
#include "server/session/stream_sequences.h"

// What every method of the service on raw bytes shares: parsing and serializing messages,
// finishing a unary call, the session header's routing check.
namespace rsp::server {

inline grpc::ServerUnaryReactor* FinishUnary(grpc::CallbackServerContext* context,
                                             grpc::Status status) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(status);
  return reactor;
}

// A message from raw bytes; `what` says where it came from in the error.
template <typename Message>
grpc::Status Parse(const grpc::ByteBuffer& bytes, const std::string& what, Message* message) {
  grpc::ByteBuffer copy(bytes);  // Shares the slices; Deserialize consumes its argument.
  if (grpc::SerializationTraits<Message>::Deserialize(&copy, message).ok()) return grpc::Status::OK;
  return {grpc::StatusCode::INVALID_ARGUMENT,
          what + " is not a valid " + Message::descriptor()->full_name() + " (" +
              std::to_string(bytes.Length()) + " bytes that do not parse)"};
}

// The bytes of a buffer, as one string (what a journal stores).
inline std::string ToBytes(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (!buffer.Dump(&slices).ok()) return bytes;
  bytes.reserve(buffer.Length());
  for (const auto& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  return bytes;
}

// MessageDigest of a buffer's bytes, slice by slice (no copy).
inline uint64_t Digest(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  server::MessageDigest digest;
  if (!buffer.Dump(&slices).ok()) return 0;
  for (const auto& slice : slices) {
    digest.Add({reinterpret_cast<const char*>(slice.begin()), slice.size()});
  }
  return digest.value();
}

template <typename Message>
grpc::Status Serialize(const Message& message, grpc::ByteBuffer* bytes) {
  bytes->Clear();  // The last write's bytes, if any: the writer wants an empty buffer.
  bool own_buffer = false;
  return grpc::SerializationTraits<Message>::Serialize(message, bytes, &own_buffer);
}

// The session the call's metadata routes to: empty when it carries no session header.
inline std::string RoutedSession(const grpc::CallbackServerContext& context) {
  const auto found = context.client_metadata().find(proto::kSessionHeader);
  if (found == context.client_metadata().end()) return {};
  return std::string(found->second.data(), found->second.size());
}

// A call routed by its header must be for the session its request names.
inline grpc::Status CheckRoute(const std::string& routed, const std::string& session_id) {
  if (routed.empty() || routed == session_id) return grpc::Status::OK;
  return {grpc::StatusCode::INVALID_ARGUMENT, std::string(proto::kSessionHeader) + " '" + routed +
                                                  "' does not match session_id '" + session_id +
                                                  "'"};
}

}  // namespace rsp::server

#endif  // RSP_SERVER_API_RAW_CALLS_H_
