#ifndef RSP_PROTO_SESSION_HEADER_H_
#define RSP_PROTO_SESSION_HEADER_H_

namespace rsp::proto {

// The request metadata key that names a call's session. A gateway in front of many servers
// routes every call of a session to its owner by this key (docker/gateway/). A server refuses a
// call whose key names another session than its request: the call was routed for someone else.
inline constexpr char kSessionHeader[] = "x-rsp-session";

}  // namespace rsp::proto

#endif  // RSP_PROTO_SESSION_HEADER_H_
