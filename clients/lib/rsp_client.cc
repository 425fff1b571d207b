#include "clients/lib/rsp_client.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include <cstdio>
#include <random>

#include "common/transport_security.h"
#include "proto/conversion.h"

namespace rsp::clients {

core::Status FromGrpc(const grpc::Status& status, const std::string& what) {
  if (status.ok()) return core::Status::Ok();
  return {core::StatusCode::kUnavailable, what + ": " + status.error_message() + " (code " +
                                              std::to_string(status.error_code()) + ")"};
}

void RouteToSession(const std::string& session_id, grpc::ClientContext* context) {
  // An id a header cannot carry is no session's: the server refuses it (INVALID_ARGUMENT).
  if (!session_id.empty() && common::IsHeaderToken(session_id)) {
    context->AddMetadata(proto::kSessionHeader, session_id);
  }
}

std::string ProposeSessionId() {
  std::random_device device;
  const uint64_t bits = (static_cast<uint64_t>(device()) << 32) | device();
  char id[24];
  std::snprintf(id, sizeof(id), "rsp-%016llx", static_cast<unsigned long long>(bits));
  return id;
}

SlamClient::SlamClient(std::shared_ptr<grpc::Channel> channel, std::chrono::milliseconds deadline)
    : channel_(std::move(channel)),
      stub_(pb::SlamService::NewStub(channel_)),
      deadline_(deadline) {}

void SlamClient::Prepare(const std::string& session_id, grpc::ClientContext* context) const {
  const auto deadline = std::chrono::system_clock::now() + deadline_;
  // A call on a channel that is not connected fails at once if the first connection attempt
  // does, and gRPC gives an attempt as little as its reconnect backoff (50 ms here: a loaded
  // machine's or a 200 ms wireless hop's handshake takes longer). So the channel gets up to
  // 5 s (within the deadline) of gRPC's own retries first; a call that still fails then says
  // why (a refused certificate, a server that is down) rather than "deadline exceeded".
  if (channel_->GetState(/*try_to_connect=*/true) != GRPC_CHANNEL_READY) {
    channel_->WaitForConnected(
        std::min(deadline, std::chrono::system_clock::now() + std::chrono::seconds(5)));
  }
  context->set_deadline(deadline);
  RouteToSession(session_id, context);
}

grpc::Status SlamClient::CreateSession(const std::string& session_id,
                                       const pb::SessionConfig& config,
                                       const core::Pose2& initial_pose, pb::Session* session) {
  pb::CreateSessionRequest request;
  request.set_session_id(session_id);
  *request.mutable_config() = config;
  request.mutable_initial_pose()->set_x(initial_pose.x);
  request.mutable_initial_pose()->set_y(initial_pose.y);
  request.mutable_initial_pose()->set_theta(initial_pose.theta);
  return CreateSession(std::move(request), session);
}

grpc::Status SlamClient::CreateSession(pb::CreateSessionRequest request, pb::Session* session) {
  if (request.session_id().empty()) request.set_session_id(ProposeSessionId());
  grpc::ClientContext context;
  Prepare(request.session_id(), &context);
  return stub_->CreateSession(&context, request, session);
}

grpc::Status SlamClient::GetPose(const std::string& session_id, uint32_t robot_id,
                                 pb::PoseResponse* pose) {
  pb::GetPoseRequest request;
  request.set_session_id(session_id);
  request.set_robot_id(robot_id);
  grpc::ClientContext context;
  Prepare(session_id, &context);
  return stub_->GetPose(&context, request, pose);
}

grpc::Status SlamClient::ExportMap(const std::string& session_id, std::string* file) {
  pb::ExportMapRequest request;
  request.set_session_id(session_id);
  grpc::ClientContext context;
  Prepare(session_id, &context);
  auto reader = stub_->ExportMap(&context, request);
  file->clear();
  pb::MapChunk chunk;
  uint64_t total = 0;
  while (reader->Read(&chunk)) {
    if (chunk.offset() != file->size()) {
      context.TryCancel();
      reader->Finish();
      return {grpc::StatusCode::DATA_LOSS, "ExportMap sent a chunk out of order"};
    }
    total = chunk.total_bytes();
    *file += chunk.data();
  }
  grpc::Status status = reader->Finish();
  if (status.ok() && file->size() != total) {
    return {grpc::StatusCode::DATA_LOSS, "ExportMap ended after " + std::to_string(file->size()) +
                                             " of " + std::to_string(total) + " bytes"};
  }
  return status;
}

grpc::Status SlamClient::CreateSessionFromMap(pb::CreateSessionRequest request,
                                              const std::string& file, pb::Session* session,
                                              size_t chunk_bytes) {
  if (request.session_id().empty()) request.set_session_id(ProposeSessionId());
  grpc::ClientContext context;
  Prepare(request.session_id(), &context);
  auto writer = stub_->CreateSessionFromMap(&context, session);
  pb::CreateFromMapMessage message;
  *message.mutable_request() = request;
  bool written = writer->Write(message);
  for (size_t at = 0; written && at < file.size(); at += chunk_bytes) {
    message.Clear();
    pb::MapChunk* chunk = message.mutable_chunk();
    chunk->set_offset(at);
    chunk->set_total_bytes(file.size());
    chunk->set_data(file.substr(at, chunk_bytes));
    written = writer->Write(message);
  }
  writer->WritesDone();  // A refused write ends the call: Finish says why.
  return writer->Finish();
}

grpc::Status SlamClient::GetSession(const std::string& session_id, pb::Session* session) {
  pb::GetSessionRequest request;
  request.set_session_id(session_id);
  grpc::ClientContext context;
  Prepare(session_id, &context);
  return stub_->GetSession(&context, request, session);
}

grpc::Status SlamClient::DeleteSession(const std::string& session_id) {
  pb::DeleteSessionRequest request;
  request.set_session_id(session_id);
  pb::DeleteSessionResponse response;
  grpc::ClientContext context;
  Prepare(session_id, &context);
  return stub_->DeleteSession(&context, request, &response);
}

grpc::Status SlamClient::GetMap(const std::string& session_id, pb::MapResponse* map) {
  constexpr int kAttempts = 20;  // A live session may change between pages: read it again.
  for (int attempt = 0; attempt < kAttempts; ++attempt) {
    pb::GetMapRequest request;
    request.set_session_id(session_id);
    map->Clear();
    bool consistent = true;
    do {
      request.set_from_index(static_cast<uint32_t>(map->landmarks_size()));
      pb::MapResponse page;
      grpc::ClientContext context;
      Prepare(session_id, &context);
      if (grpc::Status status = stub_->GetMap(&context, request, &page); !status.ok()) {
        return status;
      }
      const int got = page.landmarks_size();
      if (request.from_index() == 0) {
        *map = std::move(page);
      } else if (page.applied_messages() != map->applied_messages() ||
                 page.total_landmarks() != map->total_landmarks()) {
        consistent = false;
      } else {
        for (auto& landmark : *page.mutable_landmarks())
          *map->add_landmarks() = std::move(landmark);
      }
      if (got == 0 && static_cast<uint32_t>(map->landmarks_size()) < map->total_landmarks()) {
        return {grpc::StatusCode::INTERNAL, "GetMap page made no progress"};
      }
    } while (consistent && static_cast<uint32_t>(map->landmarks_size()) < map->total_landmarks());
    if (consistent) return grpc::Status::OK;
  }
  return {grpc::StatusCode::ABORTED,
          "the map kept changing while its pages were read; read it when the session is idle"};
}

grpc::Status SlamClient::GetStats(const std::string& session_id, pb::StatsResponse* stats) {
  pb::GetStatsRequest request;
  request.set_session_id(session_id);
  grpc::ClientContext context;
  Prepare(session_id, &context);
  return stub_->GetStats(&context, request, stats);
}

grpc::Status SlamClient::ListSessions(pb::ListSessionsResponse* sessions) {
  grpc::ClientContext context;
  Prepare("", &context);
  return stub_->ListSessions(&context, pb::ListSessionsRequest(), sessions);
}

grpc::Status SlamClient::GetTrajectoryPage(const std::string& session_id, uint64_t from,
                                           int max_poses, pb::TrajectoryResponse* page) {
  pb::GetTrajectoryRequest request;
  request.set_session_id(session_id);
  request.set_from_index(from);
  request.set_max_poses(max_poses);
  grpc::ClientContext context;
  Prepare(session_id, &context);
  return stub_->GetTrajectory(&context, request, page);
}

grpc::Status SlamClient::GetTrajectory(const std::string& session_id,
                                       std::vector<pb::TimedPose>* poses, uint64_t from,
                                       int page_poses) {
  poses->clear();
  for (uint64_t next = from;;) {
    pb::TrajectoryResponse page;
    const grpc::Status status = GetTrajectoryPage(session_id, next, page_poses, &page);
    if (!status.ok()) return status;
    if (page.oldest_index() > next) {
      return {grpc::StatusCode::DATA_LOSS,
              "the server forgot the poses before index " + std::to_string(page.oldest_index())};
    }
    poses->insert(poses->end(), page.poses().begin(), page.poses().end());
    next = page.first_index() + static_cast<uint64_t>(page.poses_size());
    if (page.poses_size() == 0 || next >= page.total()) return grpc::Status::OK;
  }
}

SensorStreamer::SensorStreamer(std::shared_ptr<grpc::Channel> channel, StreamerOptions options)
    : stub_(pb::SlamService::NewStub(std::move(channel))), options_(std::move(options)) {}

SensorStreamer::~SensorStreamer() { CloseConnection(); }

namespace {

// The inputs a message numbers: a batch's, or itself.
uint64_t InputCount(const pb::SensorMessage& message) {
  return message.has_batch() ? static_cast<uint64_t>(message.batch().inputs_size()) : 1;
}

}  // namespace

void SensorStreamer::ReadAcks(grpc::ClientReaderWriter<pb::SensorMessage, pb::StreamAck>* stream) {
  pb::StreamAck ack;
  while (stream->Read(&ack)) {
    std::lock_guard<std::mutex> lock(mutex_);
    acknowledged_ = std::max(acknowledged_, ack.applied_sequence());
    while (!unacked_.empty() && unacked_.front().sequence() <= acknowledged_) {
      pb::SensorMessage& front = unacked_.front();
      const uint64_t inputs = InputCount(front);
      if (front.sequence() + inputs - 1 <= acknowledged_) {
        unacked_inputs_ -= inputs;
        unacked_.pop_front();
        continue;
      }
      // The ack ends inside a batch: a resend starts after it.
      const uint64_t done = acknowledged_ - front.sequence() + 1;
      front.mutable_batch()->mutable_inputs()->DeleteSubrange(0, static_cast<int>(done));
      front.set_sequence(acknowledged_ + 1);
      unacked_inputs_ -= done;
      break;
    }
    for (const auto& rejection : ack.rejections()) rejections_.push_back(rejection);
    opened_ = true;
    changed_.notify_all();
  }
  std::lock_guard<std::mutex> lock(mutex_);
  broken_ = true;
  changed_.notify_all();
}

grpc::Status SensorStreamer::CloseConnection() {
  // A stream that ended by itself keeps the server's status; a live one is cut.
  if (context_ && !broken()) context_->TryCancel();
  if (reader_.joinable()) reader_.join();
  grpc::Status status;
  if (stream_) status = stream_->Finish();
  stream_.reset();
  context_.reset();
  return status;
}

namespace {

// Answers about the request itself, which a reconnect would only repeat.
bool IsPermanent(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::PERMISSION_DENIED:
    case grpc::StatusCode::UNIMPLEMENTED:
      return true;
    default:
      return false;
  }
}

}  // namespace

grpc::Status SensorStreamer::Connect() {
  auto backoff = options_.initial_backoff;
  // The bound is per outage: a link that comes back starts the count again (counted over the
  // run, six 3-s cuts of a wireless link once ended a run it would have carried through). The
  // link is back when the server answers `open` having applied more than at the outage's start:
  // on a slow link the resend of the backlog may itself be cut, and that is progress, not the
  // same outage (a server that answers and applies nothing never resets it).
  int tries = 0;
  uint64_t applied_at_start = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    applied_at_start = acknowledged_;
  }
  for (int attempt = 0;; ++attempt) {
    CloseConnection();
    if (connected_once_ || attempt > 0) {
      ++reconnects_;
      if (++tries > options_.max_reconnects) {
        return {grpc::StatusCode::UNAVAILABLE, "gave up after " +
                                                   std::to_string(options_.max_reconnects) +
                                                   " reconnect attempts in one outage"};
      }
    }
    if (attempt > 0) {
      std::this_thread::sleep_for(backoff);
      backoff = std::min(options_.max_backoff, backoff * 2);
    }
    context_ = std::make_unique<grpc::ClientContext>();
    RouteToSession(options_.session_id, context_.get());
    stream_ = stub_->StreamSensors(context_.get());
    {
      std::lock_guard<std::mutex> lock(mutex_);
      opened_ = false;
      broken_ = false;
    }
    pb::SensorMessage open;
    open.mutable_open()->set_session_id(options_.session_id);
    open.mutable_open()->set_stream_id(options_.stream_id);
    if (stream_->Write(open)) {
      reader_ = std::thread([this, stream = stream_.get()] { ReadAcks(stream); });
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [&] { return opened_ || broken_; });
      if (opened_ && acknowledged_ > applied_at_start) {  // Progress: a new outage from here.
        applied_at_start = acknowledged_;
        tries = 0;
        backoff = options_.initial_backoff;
      }
      if (opened_) {
        // The server said where this stream stands: resend only what it has not applied.
        const std::vector<pb::SensorMessage> resend(unacked_.begin(), unacked_.end());
        lock.unlock();
        bool ok = true;
        for (const auto& message : resend) ok = ok && Write(message);
        if (ok) {
          connected_once_ = true;
          return grpc::Status::OK;
        }
      }
    }
    const grpc::Status status = CloseConnection();
    if (IsPermanent(status)) return status;
  }
}

bool SensorStreamer::Write(const pb::SensorMessage& message) {
  bytes_sent_ += message.ByteSizeLong();
  ++messages_sent_;
  return stream_->Write(message);
}

bool SensorStreamer::broken() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return broken_;
}

bool SensorStreamer::Batchable(const pb::SensorMessage& message) const {
  switch (message.payload_case()) {
    case pb::SensorMessage::kOdometry:
    case pb::SensorMessage::kControl:
    case pb::SensorMessage::kScan:
    case pb::SensorMessage::kObservations:
    case pb::SensorMessage::kEndOfInput:
    case pb::SensorMessage::kRobotSightings:
      return options_.batch_ms.count() > 0 &&
             (batch_.batch().inputs_size() == 0 || message.robot_id() == batch_.robot_id());
    default:
      return false;  // A join, or a message that is not an input.
  }
}

grpc::Status SensorStreamer::Send(pb::SensorMessage message) {
  if (!connected_once_) {
    // A new streamer on a stream the session already has (a restarted bridge) goes on after
    // the session's last sequence: numbered from 1, its messages would pass for resent ones
    // and be skipped.
    if (grpc::Status status = Connect(); !status.ok()) return status;
    std::lock_guard<std::mutex> lock(mutex_);
    next_sequence_ = std::max(next_sequence_, acknowledged_ + 1);
  }
  if (!Batchable(message)) {
    if (grpc::Status flushed = Flush(); !flushed.ok()) return flushed;
    message.set_sequence(next_sequence_++);
    return Transmit(std::move(message));
  }
  const auto now = std::chrono::steady_clock::now();
  pb::InputBatch* batch = batch_.mutable_batch();
  if (batch->inputs_size() == 0) {
    batch_.set_sequence(next_sequence_);
    batch_.set_robot_id(message.robot_id());
    batch_started_ = now;
  }
  ++next_sequence_;
  const double first_time = batch->inputs_size() > 0 ? batch->inputs(0).time() : message.time();
  const bool motion = message.has_odometry() || message.has_control();
  // A scan ends its batch; one the session interpolates between its neighbours is applied
  // with the motion after it, which then ends the batch.
  const bool ends = (options_.interpolated_scans ? motion && batch_sensed_ : !motion) ||
                    message.has_end_of_input() ||
                    batch->inputs_size() + 1 >= proto::kMaxBatchInputs ||
                    message.time() - first_time >= 1e-3 * options_.batch_ms.count() ||
                    now - batch_started_ >= options_.batch_ms;
  batch_sensed_ = batch_sensed_ || !motion;
  message.clear_sequence();
  message.clear_robot_id();
  *batch->add_inputs() = std::move(message);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++gathered_;
  }
  return ends ? Flush() : grpc::Status::OK;
}

grpc::Status SensorStreamer::Flush() {
  const int inputs = batch_.batch().inputs_size();
  if (inputs == 0) return grpc::Status::OK;
  pb::SensorMessage message;
  if (inputs == 1) {  // Alone it goes as itself: what every server reads.
    message = std::move(*batch_.mutable_batch()->mutable_inputs(0));
    message.set_sequence(batch_.sequence());
    message.set_robot_id(batch_.robot_id());
  } else {
    message = std::move(batch_);
    message.set_time(message.batch().inputs(inputs - 1).time());
  }
  batch_.Clear();
  batch_sensed_ = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    gathered_ = 0;
  }
  return Transmit(std::move(message));
}

grpc::Status SensorStreamer::Transmit(pb::SensorMessage message) {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return unacked_inputs_ < options_.max_unacked || broken_; });
    unacked_inputs_ += InputCount(message);
    unacked_.push_back(message);
  }
  // A (re)connection resends every unacknowledged message, this one included.
  if (broken()) return Connect();
  if (Write(message)) return grpc::Status::OK;
  return Connect();
}

grpc::Status SensorStreamer::Finish() {
  if (grpc::Status flushed = Flush(); !flushed.ok()) return flushed;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [&] { return unacked_.empty() || broken_; });
      if (unacked_.empty()) break;
    }
    grpc::Status status = Connect();
    if (!status.ok()) return status;
  }
  if (!stream_ || broken()) {
    CloseConnection();
    return grpc::Status::OK;  // Everything was acknowledged before the link went.
  }
  stream_->WritesDone();
  if (reader_.joinable()) reader_.join();
  grpc::Status status = stream_->Finish();
  stream_.reset();
  context_.reset();
  // Every message was acknowledged before this: a link cut while closing loses nothing.
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE) status = grpc::Status::OK;
  return status;
}

void SensorStreamer::BreakLink() {
  if (context_) context_->TryCancel();
}

uint64_t SensorStreamer::acknowledged() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return acknowledged_;
}

size_t SensorStreamer::unacknowledged() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return unacked_inputs_ + gathered_;
}

int SensorStreamer::reconnects() const { return reconnects_; }
uint64_t SensorStreamer::bytes_sent() const { return bytes_sent_; }

std::vector<pb::Rejection> SensorStreamer::rejections() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return rejections_;
}

void WatchedMap::Apply(const pb::Update& update) {
  if (update.snapshot()) landmarks.clear();
  robot_time = update.robot_time();
  applied_messages = update.applied_messages();
  pose = proto::FromProto(update.pose());
  for (const auto& landmark : update.landmarks())
    landmarks[landmark.id()] = proto::FromProto(landmark);
  for (const int64_t id : update.removed_landmarks()) landmarks.erase(id);
  conflated_updates = update.conflated_updates();
  ++updates;
  final = update.final();
}

MapWatcher::MapWatcher(std::shared_ptr<grpc::Channel> channel, std::string session_id,
                       double max_pose_rate_hz, bool every_pose)
    : stub_(pb::SlamService::NewStub(std::move(channel))),
      session_id_(std::move(session_id)),
      max_pose_rate_hz_(max_pose_rate_hz),
      every_pose_(every_pose) {}

grpc::Status MapWatcher::Run(const Callback& on_update) {
  pb::WatchRequest request;
  request.set_session_id(session_id_);
  request.set_max_pose_rate_hz(max_pose_rate_hz_);
  request.set_every_pose(every_pose_);
  request.set_max_update_rate_hz(max_update_rate_hz_);
  auto backoff = std::chrono::milliseconds(50);
  auto outage_start = std::chrono::steady_clock::now();
  uint64_t conflated_earlier = 0;  // Each stream counts its own.
  bool saw_final = false;
  for (;;) {
    std::unique_ptr<grpc::ClientReader<pb::Update>> reader;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (cancelled_) return {grpc::StatusCode::CANCELLED, "the watcher was cancelled"};
      context_ = std::make_unique<grpc::ClientContext>();
      RouteToSession(session_id_, context_.get());
      reader = stub_->Watch(context_.get(), request);
    }
    pb::Update update;
    bool heard = false;
    while (reader->Read(&update)) {
      heard = true;
      map_.Apply(update);
      map_.conflated_updates += conflated_earlier;
      if (on_update && !update.more_follows()) on_update(update, map_);  // Whole maps only.
    }
    const grpc::Status status = reader->Finish();
    if (max_outage_.count() == 0) return status;
    const auto code = status.error_code();
    if (saw_final && (code == grpc::StatusCode::NOT_FOUND || (heard && map_.final))) {
      return grpc::Status::OK;  // Deleted: the final update was the end.
    }
    if (code != grpc::StatusCode::OK && code != grpc::StatusCode::UNAVAILABLE &&
        code != grpc::StatusCode::DEADLINE_EXCEEDED) {
      return status;  // Not an outage: NOT_FOUND, PERMISSION_DENIED, CANCELLED...
    }
    saw_final = map_.final;
    conflated_earlier = map_.conflated_updates;
    const auto now = std::chrono::steady_clock::now();
    if (heard) {  // A new outage starts.
      outage_start = now;
      backoff = std::chrono::milliseconds(50);
    }
    if (now - outage_start > max_outage_) {
      return {
          code,
          "the watcher gave up after " +
              std::to_string(
                  std::chrono::duration_cast<std::chrono::seconds>(now - outage_start).count()) +
              " s without the server: " + status.error_message()};
    }
    std::unique_lock<std::mutex> lock(mutex_);
    if (cancelled_changed_.wait_for(lock, backoff, [&] { return cancelled_; })) {
      return {grpc::StatusCode::CANCELLED, "the watcher was cancelled"};
    }
    backoff = std::min(backoff * 2, std::chrono::milliseconds(2000));
    ++reconnects_;
  }
}

void MapWatcher::Cancel() {
  std::lock_guard<std::mutex> lock(mutex_);
  cancelled_ = true;
  if (context_) context_->TryCancel();
  cancelled_changed_.notify_all();
}

}  // namespace rsp::clients
