#ifndef RSP_SERVER_API_WATCH_REACTOR_H_
#define RSP_SERVER_API_WATCH_REACTOR_H_

#include <grpcpp/grpcpp.h>

#include <deque>
#include <memory>

#include "proto/rsp/v1/rsp.pb.h"
#include "server/session/session.h"

namespace rsp::server {

// What a watcher asked for (WatchRequest).
struct WatchOptions {
  double min_pose_interval_s = 0.0;  // Pose-only updates closer in robot time are skipped.
  double max_update_rate_hz = 0.0;   // Updates per second of wall time; 0: no limit.
  bool every_pose = false;           // Merged updates carry their poses.
  size_t max_message_bytes = 0;      // An update over it goes as several.
};

// Watch's reactor: writes the session's updates to one watcher until the final one. With a
// max_update_rate_hz, what is queued while the rate is used up goes as one merged update.
grpc::ServerWriteReactor<grpc::ByteBuffer>* StartWatch(std::shared_ptr<Session> session,
                                                       const WatchOptions& options);

// A Watch call refused before it started.
grpc::ServerWriteReactor<grpc::ByteBuffer>* RefuseWatch(grpc::Status status);

// An update over `limit` bytes as several: the first keeps everything but the landmarks that
// do not fit; the others carry the rest, each with the first's pose and counts.
std::deque<::rsp::v1::Update> SplitUpdate(::rsp::v1::Update update, size_t limit);

}  // namespace rsp::server

#endif  // RSP_SERVER_API_WATCH_REACTOR_H_
