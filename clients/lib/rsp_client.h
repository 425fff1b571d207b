#ifndef RSP_CLIENTS_LIB_RSP_CLIENT_H_
#define RSP_CLIENTS_LIB_RSP_CLIENT_H_

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "clients/lib/channel_security.h"
#include "core/common/status.h"
#include "core/filter/slam_filter.h"
#include "proto/rsp/v1/rsp.grpc.pb.h"
#include "proto/session_header.h"

// The client side of rsp.v1, shared by rsp-watch, rsp-eval and the Player bridge.
namespace rsp::clients {

namespace pb = ::rsp::v1;

// A failed call as the clients report it: UNAVAILABLE, "what: message (code N)"; OK stays OK.
core::Status FromGrpc(const grpc::Status& status, const std::string& what);

// Adds the session header (proto::kSessionHeader) to a call's metadata, so that a gateway routes it
// to the session's server; nothing for an empty id or one that cannot be a header value.
void RouteToSession(const std::string& session_id, grpc::ClientContext* context);

// A fresh random session id ("rsp-" and 16 hex digits, 64 bits of randomness).
std::string ProposeSessionId();

// Session lifecycle and unary reads, each with a deadline.
class SlamClient {
 public:
  explicit SlamClient(std::shared_ptr<grpc::Channel> channel,
                      std::chrono::milliseconds deadline = std::chrono::seconds(10));

  // Creates a session from `config` at `initial_pose` (pose known). An empty id is replaced by
  // ProposeSessionId(): the client always names the session, so that a gateway can route the
  // CreateSession call to the server that will own it. The response names the session.
  grpc::Status CreateSession(const std::string& session_id, const pb::SessionConfig& config,
                             const core::Pose2& initial_pose, pb::Session* session);
  // The same from a whole request (a team's, say); an empty id is proposed as above.
  grpc::Status CreateSession(pb::CreateSessionRequest request, pb::Session* session);
  // The pose of robot `robot_id` (0 unless the session hosts a team).
  grpc::Status GetPose(const std::string& session_id, uint32_t robot_id, pb::PoseResponse* pose);
  grpc::Status GetSession(const std::string& session_id, pb::Session* session);
  grpc::Status DeleteSession(const std::string& session_id);
  // The sessions the caller may read (the server leaves out the others).
  grpc::Status ListSessions(pb::ListSessionsResponse* sessions);
  // The whole map, page by page when it is larger than one message (all pages of one state:
  // re-read while the session moves on between them).
  grpc::Status GetMap(const std::string& session_id, pb::MapResponse* map);
  grpc::Status GetStats(const std::string& session_id, pb::StatsResponse* stats);
  // Up to max_poses of the session's published poses from index `from` (see GetTrajectory).
  grpc::Status GetTrajectoryPage(const std::string& session_id, uint64_t from, int max_poses,
                                 pb::TrajectoryResponse* page);
  // Every pose from index `from` on, page by page; DATA_LOSS when the server forgot some.
  grpc::Status GetTrajectory(const std::string& session_id, std::vector<pb::TimedPose>* poses,
                             uint64_t from = 0, int page_poses = 2000);
  // The session's map file (ExportMap's chunks joined, checked to add up to the whole file).
  grpc::Status ExportMap(const std::string& session_id, std::string* file);
  // A session on a map file (CreateSessionFromMap): `request` gives its mode (LOCALIZATION or
  // CONTINUE), config and start; an empty id is proposed as CreateSession's.
  grpc::Status CreateSessionFromMap(pb::CreateSessionRequest request, const std::string& file,
                                    pb::Session* session, size_t chunk_bytes = size_t{1} << 20);

 private:
  void Prepare(const std::string& session_id, grpc::ClientContext* context) const;

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::SlamService::Stub> stub_;
  std::chrono::milliseconds deadline_;
};

struct StreamerOptions {
  std::string session_id;
  std::string stream_id = "sensors";
  size_t max_unacked = 20000;  // Send() blocks while this many messages await an ack.
  // Attempts within one outage; then Send/Finish fail UNAVAILABLE. A reconnect that succeeds
  // ends the outage: the next one has its own attempts.
  int max_reconnects = 50;
  std::chrono::milliseconds initial_backoff{20};
  std::chrono::milliseconds max_backoff{2000};
  // Inputs go in batches (SensorMessage.batch) of at most this span: a batch is sent with a
  // scan, observations or sightings (the odometry since the last one and it), at end_of_input,
  // when its inputs span batch_ms of robot time or its first waited batch_ms on the wall clock,
  // at 256 inputs, and at Flush() and Finish(). 0: every input alone. At most kMaxBatchMs.
  std::chrono::milliseconds batch_ms{100};
  // The session interpolates scans between their odometry neighbours (scan_timing
  // INTERPOLATE): a scan is applied with the motion after it, so that motion ends its batch
  // (otherwise the scan would wait a batch at the server).
  bool interpolated_scans = false;
};
inline constexpr std::chrono::milliseconds kMaxBatchMs{100};

// Streams one source's sensor messages into a session. Every message keeps its sequence number
// until the server acknowledges it; when the stream breaks the streamer reconnects with
// exponential backoff, learns from the server where it stands and resends exactly the messages
// not yet applied, so nothing is lost or applied twice. Send and Finish belong to one thread.
class SensorStreamer {
 public:
  SensorStreamer(std::shared_ptr<grpc::Channel> channel, StreamerOptions options);
  ~SensorStreamer();

  // Numbers and sends one message (its sequence is overwritten), or adds it to the batch being
  // gathered (StreamerOptions::batch_ms).
  grpc::Status Send(pb::SensorMessage message);
  // Sends the batch being gathered, if any (a source that pauses calls it within batch_ms).
  grpc::Status Flush();

  // Closes the stream once every message has been acknowledged.
  grpc::Status Finish();

  // Cuts the current link as a dropped connection would (for tests and link emulation).
  void BreakLink();

  uint64_t next_sequence() const { return next_sequence_; }  // The next Send's.
  uint64_t acknowledged() const;
  // Inputs sent (or queued to resend, or gathered in a batch) and not yet acknowledged.
  size_t unacknowledged() const;
  size_t max_unacknowledged() const { return options_.max_unacked; }
  std::chrono::milliseconds batch_ms() const { return options_.batch_ms; }
  int reconnects() const;
  uint64_t bytes_sent() const;
  uint64_t messages_sent() const { return messages_sent_; }  // gRPC messages, re-sends too.
  std::vector<pb::Rejection> rejections() const;

 private:
  grpc::Status Connect();
  void ReadAcks(grpc::ClientReaderWriter<pb::SensorMessage, pb::StreamAck>* stream);
  grpc::Status CloseConnection();  // Returns the closed stream's status.
  bool Write(const pb::SensorMessage& message);
  bool broken() const;
  grpc::Status Transmit(pb::SensorMessage message);  // One numbered message onto the stream.
  // Whether `message` may join the batch being gathered, and whether it then ends it.
  bool Batchable(const pb::SensorMessage& message) const;

  std::unique_ptr<pb::SlamService::Stub> stub_;
  StreamerOptions options_;
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReaderWriter<pb::SensorMessage, pb::StreamAck>> stream_;
  std::thread reader_;
  uint64_t next_sequence_ = 1;
  uint64_t bytes_sent_ = 0;
  uint64_t messages_sent_ = 0;
  int reconnects_ = 0;
  bool connected_once_ = false;
  pb::SensorMessage batch_;  // Being gathered (its inputs unnumbered; sequence: the first's).
  std::chrono::steady_clock::time_point batch_started_;
  bool batch_sensed_ = false;  // batch_ holds a scan, observations or sightings.

  mutable std::mutex mutex_;  // Guards everything below (shared with the reader thread).
  std::condition_variable changed_;
  std::deque<pb::SensorMessage> unacked_;  // Messages, a batch's first inputs trimmed when acked.
  size_t unacked_inputs_ = 0;
  size_t gathered_ = 0;  // Inputs in batch_ (read by unacknowledged() from other threads).
  uint64_t acknowledged_ = 0;
  bool opened_ = false;  // The server answered this connection's `open`.
  bool broken_ = true;   // No usable connection.
  std::vector<pb::Rejection> rejections_;
};

// The map as a watcher reconstructs it from a snapshot and the deltas after it.
struct WatchedMap {
  double robot_time = 0.0;
  uint64_t applied_messages = 0;
  core::PoseEstimate pose;
  std::map<int64_t, core::LandmarkEstimate> landmarks;
  uint64_t conflated_updates = 0;
  int64_t updates = 0;
  bool final = false;

  void Apply(const pb::Update& update);
};

// Watches a session until its final update, an error, or Cancel(). With ReconnectFor, a
// broken stream (a cut link, a restarting server) is watched again with backoff, from a fresh
// snapshot, so that a client following a session outlives an outage of the server.
class MapWatcher {
 public:
  using Callback = std::function<void(const pb::Update& update, const WatchedMap& map)>;

  // max_pose_rate_hz: 0 for every filter step; otherwise pose-only updates are thinned.
  // every_pose: updates a slow watcher's queue merged still bring their poses
  // (Update.passed_poses).
  MapWatcher(std::shared_ptr<grpc::Channel> channel, std::string session_id,
             double max_pose_rate_hz = 0.0, bool every_pose = false);

  // Before Run(): watch again after a break for up to `max_outage` per outage (0: never, the
  // default). A final update is checked with one more Watch: a stopping server's final is
  // followed by its restart's snapshot, a deleted session's by NOT_FOUND (Run then returns OK).
  void ReconnectFor(std::chrono::milliseconds max_outage) { max_outage_ = max_outage; }
  // Before Run(): at most this many updates per second of wall time, each carrying what
  // gathered since the last (WatchRequest.max_update_rate_hz; 0, the default: no limit).
  void LimitUpdateRate(double updates_per_second) { max_update_rate_hz_ = updates_per_second; }

  // Blocks, calling `on_update` after each update is applied to map().
  grpc::Status Run(const Callback& on_update = {});
  void Cancel();  // Any thread.
  const WatchedMap& map() const { return map_; }
  int reconnects() const { return reconnects_; }  // After Run().

 private:
  std::unique_ptr<pb::SlamService::Stub> stub_;
  std::string session_id_;
  double max_pose_rate_hz_;
  bool every_pose_;
  double max_update_rate_hz_ = 0.0;
  std::chrono::milliseconds max_outage_{0};
  std::mutex mutex_;  // Guards context_ and cancelled_ (Cancel() comes from any thread).
  std::condition_variable cancelled_changed_;
  std::unique_ptr<grpc::ClientContext> context_;
  bool cancelled_ = false;
  WatchedMap map_;
  int reconnects_ = 0;
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_LIB_RSP_CLIENT_H_
