#ifndef RSP_SERVER_API_WATCH_REACTOR_H_
#define RSP_SERVER_API_WATCH_REACTOR_H_

#include <grpcpp/grpcpp.h>

#include <deque>
#include <memory>

#include "proto/rsp/v1/rsp.pb.h"
#include "server/session/session.h"

namespace rsp::server {

// Watch's reactor: writes the session's updates to one watcher until the final one. Pose-only
// updates come at most every `min_pose_interval_s` (0: every step), with `every_pose` merged
// updates carry their poses; an update over
// `max_message_bytes` goes as several.
grpc::ServerWriteReactor<grpc::ByteBuffer>* StartWatch(std::shared_ptr<Session> session,
                                                       double min_pose_interval_s, bool every_pose,
                                                       size_t max_message_bytes);

// A Watch call refused before it started.
grpc::ServerWriteReactor<grpc::ByteBuffer>* RefuseWatch(grpc::Status status);

// An update over `limit` bytes as several: the first keeps everything but the landmarks that
// do not fit; the others carry the rest, each with the first's pose and counts.
std::deque<::rsp::v1::Update> SplitUpdate(::rsp::v1::Update update, size_t limit);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_WATCH_REACTOR_H_
