// Maps as files over the API: ExportMap streams a session's map file in chunks;
// CreateSessionFromMap takes a request and a map file in chunks and starts a session on it.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <functional>
#include <memory>
#include <string>

#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/map_file.h"
#include "proto/rsp/storage/v1/storage.pb.h"
#include "server/api/raw_calls.h"
#include "server/api/slam_service.h"
#include "server/api/unary_calls.h"

namespace rsp::server {
namespace {

namespace pb = ::rsp::v1;
using proto::ToGrpcStatus;
using proto::ToProto;

constexpr size_t kDefaultChunkBytes = size_t{1} << 20;

// The session's published map as a file: its confirmed landmarks, pose and config.
std::string MapFileOf(const Session& session) {
  const SessionSnapshot snapshot = session.Snapshot();
  pb::SavedMap map;
  map.set_format_version(proto::kMapFormatVersion);
  map.set_source_session_id(session.id());
  map.set_robot_time(snapshot.estimate.time);
  map.set_applied_messages(snapshot.applied_messages);
  ToProto(session.options(), map.mutable_config());
  ToProto(snapshot.estimate.pose, map.mutable_pose());
  for (const core::LandmarkEstimate& landmark : snapshot.estimate.landmarks) {
    if (landmark.status == core::LandmarkStatus::kConfirmed) ToProto(landmark, map.add_landmarks());
  }
  map.set_created_by("rsp-server");
  return proto::EncodeMapFile(map);
}

// Writes one file's chunks in order, each after the last is written.
class MapWriter : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  MapWriter(std::string file, size_t chunk_bytes)
      : file_(std::move(file)), chunk_bytes_(chunk_bytes) {}
  void Start() { WriteNext(); }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish({grpc::StatusCode::CANCELLED, "the client stopped reading the map"});
      return;
    }
    WriteNext();
  }
  void OnDone() override { delete this; }

 private:
  void WriteNext() {
    if (offset_ >= file_.size()) {
      Finish(grpc::Status::OK);
      return;
    }
    pb::MapChunk chunk;
    chunk.set_offset(offset_);
    chunk.set_total_bytes(file_.size());
    const size_t bytes = std::min(chunk_bytes_, file_.size() - offset_);
    chunk.set_data(file_.substr(offset_, bytes));
    offset_ += bytes;
    const grpc::Status status = Serialize(chunk, &buffer_);
    if (!status.ok()) {
      Finish(status);
      return;
    }
    StartWrite(&buffer_);
  }

  const std::string file_;
  const size_t chunk_bytes_;
  size_t offset_ = 0;
  grpc::ByteBuffer buffer_;
};

}  // namespace

grpc::ServerWriteReactor<grpc::ByteBuffer>* SlamServiceImpl::ExportMap(Context* context,
                                                                       const Bytes* request) {
  pb::ExportMapRequest parsed;
  std::shared_ptr<Session> session;
  grpc::Status status =
      OpenSessionRead(service_, context, "ExportMap", *request, &parsed, &session);
  const size_t max_bytes = service_.limits.max_message_bytes;
  const size_t limit = max_bytes > 1024 ? max_bytes - 1024 : 1024;
  if (status.ok() && parsed.chunk_bytes() > limit) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              "chunk_bytes " + std::to_string(parsed.chunk_bytes()) +
                  " is over this server's message limit (" + std::to_string(limit) + ")"};
  }
  if (!status.ok()) {
    auto* failed = new MapWriter("", 1);  // Never written: finished at once.
    failed->Finish(status);
    return failed;
  }
  const size_t chunk =
      parsed.chunk_bytes() ? parsed.chunk_bytes() : std::min(kDefaultChunkBytes, limit);
  auto* writer = new MapWriter(MapFileOf(*session), chunk);  // A map file is never empty.
  writer->Start();
  return writer;
}

namespace {

// Reads the request, then the map file's chunks; the session is built once the client is done.
class MapReader : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  using Done = std::function<void(MapReader*, pb::CreateSessionRequest, std::string file)>;
  // `read`: false for a call refused before its first message (finished by the caller).
  explicit MapReader(Done done, bool read = true) : done_(std::move(done)) {
    if (read) StartRead(&buffer_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // The client is done sending.
      if (!has_request_) {
        Finish({grpc::StatusCode::INVALID_ARGUMENT,
                "CreateSessionFromMap's first message must be the request"});
        return;
      }
      done_(this, std::move(request_), std::move(file_));
      return;
    }
    pb::CreateFromMapMessage message;
    grpc::Status status = Parse(buffer_, "message " + std::to_string(messages_ + 1), &message);
    ++messages_;
    if (status.ok()) status = Take(&message);
    if (!status.ok()) {
      Finish(status);
      return;
    }
    StartRead(&buffer_);
  }
  void OnCancel() override { cancelled_ = true; }
  void OnDone() override { delete this; }
  bool cancelled() const { return cancelled_; }

 private:
  grpc::Status Take(pb::CreateFromMapMessage* message) {
    if (message->has_request()) {
      if (has_request_) return {grpc::StatusCode::INVALID_ARGUMENT, "a second request"};
      request_ = std::move(*message->mutable_request());
      has_request_ = true;
      return grpc::Status::OK;
    }
    if (!has_request_) {
      return {grpc::StatusCode::INVALID_ARGUMENT, "the map's chunks came before the request"};
    }
    const pb::MapChunk& chunk = message->chunk();
    if (chunk.total_bytes() > proto::kMaxMapFileBytes) {
      return {grpc::StatusCode::RESOURCE_EXHAUSTED,
              "the map file is " + std::to_string(chunk.total_bytes()) +
                  " bytes, over the limit of " + std::to_string(proto::kMaxMapFileBytes)};
    }
    if (chunk.offset() != file_.size() ||
        file_.size() + chunk.data().size() > chunk.total_bytes()) {
      return {grpc::StatusCode::INVALID_ARGUMENT,
              "chunk at offset " + std::to_string(chunk.offset()) + " of " +
                  std::to_string(chunk.data().size()) + " bytes does not follow the " +
                  std::to_string(file_.size()) + " bytes so far (of " +
                  std::to_string(chunk.total_bytes()) + ")"};
    }
    if (file_.empty()) file_.reserve(chunk.total_bytes());
    file_ += chunk.data();
    return grpc::Status::OK;
  }

  Done done_;
  grpc::ByteBuffer buffer_;
  uint64_t messages_ = 0;
  bool has_request_ = false;
  pb::CreateSessionRequest request_;
  std::string file_;
  std::atomic<bool> cancelled_{false};
};

}  // namespace

grpc::ServerReadReactor<grpc::ByteBuffer>* SlamServiceImpl::CreateSessionFromMap(Context* context,
                                                                                 Bytes* response) {
  auto creation = std::make_shared<Creation>();
  const grpc::Status authenticated =
      service_.access->Authenticate(*context, "CreateSessionFromMap", &creation->caller);
  if (!authenticated.ok()) {
    auto* failed = new MapReader({}, /*read=*/false);
    failed->Finish(authenticated);
    return failed;
  }
  return new MapReader([this, context, response, creation](
                           MapReader* reader, pb::CreateSessionRequest request, std::string file) {
    grpc::Status status = CheckCreate(*context, creation->caller, request, &creation->options,
                                      &creation->initial, &creation->team);
    const bool localization = request.mode() == pb::SESSION_MODE_LOCALIZATION;
    if (status.ok() && !localization && request.mode() != pb::SESSION_MODE_CONTINUE) {
      status = {grpc::StatusCode::INVALID_ARGUMENT,
                "a session from a map has mode LOCALIZATION or CONTINUE, not " +
                    pb::SessionMode_Name(request.mode())};
    }
    if (status.ok() && request.relocalize() && !localization) {
      status = {grpc::StatusCode::INVALID_ARGUMENT, "relocalize is for LOCALIZATION sessions"};
    }
    if (!status.ok()) {
      if (status.error_code() != grpc::StatusCode::PERMISSION_DENIED) {  // Audited already.
        service_.access->Audit(creation->caller, request.session_id(), status);
      }
      reader->Finish(status);
      return;
    }
    creation->request = std::make_shared<pb::CreateSessionRequest>(std::move(request));
    // Decoding a map file of up to 512 MiB is the builder thread's work, not a gRPC thread's.
    creation->prepare = [file = std::move(file), localization](Creation* made) mutable {
      pb::SavedMap map;
      auto starting = std::make_shared<core::StartingMap>();
      core::Status status = proto::DecodeMapFile(file, &map);
      if (status.ok()) {
        status = proto::ToStartingMap(
            map, localization ? core::MapMode::kLocalization : core::MapMode::kContinue,
            made->request->relocalize(), starting.get());
      }
      if (!status.ok()) return ToGrpcStatus(status);
      storage::v1::StoredSession stored;
      *stored.mutable_request() = *made->request;
      stored.set_map_file(std::move(file));
      stored.set_owner(made->caller.principal->name);
      made->stored = stored.SerializeAsString();
      made->map = std::move(starting);
      return grpc::Status::OK;
    };
    BuildSession(
        creation, [reader] { return reader->cancelled(); },
        [reader, response](const grpc::Status& status, const pb::Session* session) {
          reader->Finish(status.ok() ? Serialize(*session, response) : status);
        });
  });
}

}  // namespace rsp::server
