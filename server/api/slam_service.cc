#include "server/api/slam_service.h"

#include <grpcpp/alarm.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <mutex>

#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/rsp/storage/v1/storage.pb.h"
#include "proto/session_header.h"
#include "server/api/raw_calls.h"
#include "server/api/session_conversion.h"
#include "server/session/stream_progress.h"

namespace rsp::server::api {

using proto::FromProto;
using proto::kSessionHeader;
using proto::ToGrpcStatus;
using proto::ToProto;

namespace {

// Acks are coalesced: at most one per stream per interval while data flows (each costs a write
// on both ends), at once when the client has finished sending.
constexpr auto kAckInterval = std::chrono::milliseconds(20);

void Describe(const server::Session& session, pb::Session* out) {
  out->set_session_id(session.id());
  ToProto(session.options(), out->mutable_config());
  ToProto(session.initial().pose, out->mutable_initial_pose());
  const server::SessionSummary summary = session.Summary();
  out->set_applied_messages(summary.applied_messages);
  out->set_robot_time(summary.robot_time);
  out->set_landmarks(summary.confirmed_landmarks);
  out->set_owner(session.owner());
  if (const core::StartingMap* map = session.starting_map()) {
    out->set_mode(map->mode == core::MapMode::kLocalization ? pb::SESSION_MODE_LOCALIZATION
                  : map->mode == core::MapMode::kContinue   ? pb::SESSION_MODE_CONTINUE
                                                            : pb::SESSION_MODE_MAPPING);
    out->set_relocalize(map->pose_unknown);
  } else {
    out->set_mode(pb::SESSION_MODE_MAPPING);
  }
}

// The fields GetMap and GetPose share, from the last published estimate.
template <typename Response>
void DescribeEstimate(double robot_time, const core::PoseEstimate& pose, uint64_t applied,
                      Response* response) {
  response->set_robot_time(robot_time);
  response->set_applied_messages(applied);
  ToProto(pose, response->mutable_pose());
}

// Forwards session callbacks to a reactor until the reactor is gone (it may end before the
// session has applied everything it queued).
template <typename Reactor>
class ReactorLink {
 public:
  explicit ReactorLink(Reactor* reactor) : reactor_(reactor) {}
  template <typename F>
  void Call(F&& f) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (reactor_) f(reactor_);
  }
  void Detach() {
    std::lock_guard<std::mutex> lock(mutex_);
    reactor_ = nullptr;
  }

 private:
  std::mutex mutex_;
  Reactor* reactor_;
};

// One sensor stream. Thread-safety: gRPC reactions and session callbacks (worker thread) meet
// under mutex_, which guards progress_ (the stream's ack state machine, server/session/
// stream_progress.h, tested under ThreadSanitizer) and the held input; StartRead/StartWrite/
// Finish run after it is released.
class IngestReactor : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  IngestReactor(server::SessionRegistry* registry, const ServiceLimits& limits,
                const security::AccessControl* access, security::Caller caller, std::string routed)
      : registry_(registry),
        access_(access),
        caller_(std::move(caller)),
        routed_(std::move(routed)),
        max_message_bytes_(limits.max_message_bytes),
        max_streams_(limits.max_streams_per_session),
        rate_(caller_.principal->max_messages_per_second >= 0.0
                  ? caller_.principal->max_messages_per_second
                  : limits.max_messages_per_second),
        link_(std::make_shared<ReactorLink<IngestReactor>>(this)),
        sink_(std::make_shared<Sink>(link_)),
        progress_(kAckInterval) {
    StartRead(&raw_read_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // The client has sent everything.
      std::unique_lock<std::mutex> lock(mutex_);
      progress_.EndReads();
      Advance(std::move(lock));
      return;
    }
    ++messages_read_;
    read_.Clear();
    if (grpc::Status parsed = Parse(
            raw_read_, "message " + std::to_string(messages_read_) + " of the stream", &read_);
        !parsed.ok()) {
      // What came before it stands; nothing after it can be trusted to be in step.
      Fail(std::unique_lock<std::mutex>(mutex_), parsed);
      return;
    }
    if (!session_) {
      Open();
      return;
    }
    Submit();
  }

  void OnWriteDone(bool ok) override {
    std::unique_lock<std::mutex> lock(mutex_);
    progress_.WriteDone();
    if (!ok) {
      finish_status_ =
          grpc::Status(grpc::StatusCode::UNAVAILABLE, "the client stopped reading acks");
      progress_.EndReads();
    }
    Advance(std::move(lock));
  }

  void OnCancel() override {
    std::unique_lock<std::mutex> lock(mutex_);
    finish_status_ = grpc::Status::CANCELLED;
    progress_.Cancel();
    Advance(std::move(lock));
  }

  void OnDone() override {
    link_->Detach();
    if (session_) session_->CloseStream();
    delete this;
  }

  // Worker thread: one input's outcome.
  void OnOutcome(const server::InputOutcome& outcome) {
    std::unique_lock<std::mutex> lock(mutex_);
    progress_.Outcome(outcome);
    Advance(std::move(lock));
  }

  // The coalescing interval has passed.
  void OnAckTimer() {
    std::unique_lock<std::mutex> lock(mutex_);
    progress_
        .TimerFired();  // Write now: never re-arm (and so destroy) this alarm from its callback.
    Advance(std::move(lock));
  }

  // Worker thread: the queue has room for the held message.
  void OnQueueSpace() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!held_) return;
    Enqueue(std::move(lock));
  }

 private:
  class Sink : public server::OutcomeSink {
   public:
    explicit Sink(std::shared_ptr<ReactorLink<IngestReactor>> link) : link_(std::move(link)) {}
    void OnOutcome(const server::InputOutcome& outcome) override {
      link_->Call([&](IngestReactor* reactor) { reactor->OnOutcome(outcome); });
    }
    void OnQueueSpace() override {
      link_->Call([](IngestReactor* reactor) { reactor->OnQueueSpace(); });
    }

   private:
    std::shared_ptr<ReactorLink<IngestReactor>> link_;
  };

  void Open() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (read_.payload_case() != pb::SensorMessage::kOpen) {
      Fail(std::move(lock),
           {grpc::StatusCode::FAILED_PRECONDITION, "the first message of a stream must be `open`"});
      return;
    }
    const std::string& id = read_.open().session_id();
    if (const core::Status valid = server::SessionRegistry::CheckId(id); !valid.ok()) {
      Fail(std::move(lock), ToGrpcStatus(valid));
      return;
    }
    const grpc::Status route = CheckRoute(routed_, id);
    if (!route.ok()) {
      Fail(std::move(lock), route);
      return;
    }
    std::shared_ptr<server::Session> session = registry_->Find(id);
    if (!session) {
      Fail(std::move(lock), {grpc::StatusCode::NOT_FOUND, "no session '" + id + "'"});
      return;
    }
    grpc::Status allowed =
        access_->Authorize(caller_, security::Permission::kStream, id, session->owner());
    if (allowed.ok()) {
      allowed = ToGrpcStatus(
          session->OpenStream(read_.open().stream_id(), caller_.principal->name, max_streams_));
      if (!allowed.ok()) access_->Audit(caller_, id, allowed);
    }
    if (!allowed.ok()) {
      Fail(std::move(lock), allowed);
      return;
    }
    session_ = std::move(session);  // Its stream is open: closed in OnDone.
    stream_id_ = read_.open().stream_id();
    tokens_ = rate_;
    last_refill_ = std::chrono::steady_clock::now();
    progress_.Opened(session_->LastSequence(stream_id_));  // Where the client resumes.
    Advance(std::move(lock));
    StartRead(&raw_read_);
  }

  void Submit() {
    std::unique_lock<std::mutex> lock(mutex_);
    pending_ = server::SensorInput();
    const size_t bytes = raw_read_.Length();
    if (read_.sequence() == 0) {
      pending_.stream_id = stream_id_;
      pending_.rejected = core::Status::InvalidArgument("sequence must be >= 1");
    } else if (!TakeToken()) {
      pending_.stream_id = stream_id_;
      pending_.sequence = read_.sequence();
      pending_.rejected = core::Status::ResourceExhausted(
          fmt::format("message {} is over the stream's limit of {:g} messages per second",
                      read_.sequence(), rate_));
    } else if (bytes > max_message_bytes_) {
      pending_.stream_id = stream_id_;
      pending_.sequence = read_.sequence();
      pending_.rejected = core::Status::ResourceExhausted(
          "message " + std::to_string(read_.sequence()) + " is " + std::to_string(bytes) +
          " bytes, over the server's limit of " + std::to_string(max_message_bytes_));
    } else {
      pending_.rejected = FromProto(read_, stream_id_, session_->options(), &pending_);
      if (pending_.rejected.ok() && session_->durable()) pending_.wire = ToBytes(raw_read_);
    }
    Enqueue(std::move(lock));
  }

  // The rate limit's token bucket (a burst of one second's worth): false when it is empty.
  bool TakeToken() {
    if (rate_ <= 0.0) return true;
    const auto now = std::chrono::steady_clock::now();
    tokens_ = std::min(rate_,
                       tokens_ + rate_ * std::chrono::duration<double>(now - last_refill_).count());
    last_refill_ = now;
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

  // Hands pending_ to the session; reads on once it is queued.
  void Enqueue(std::unique_lock<std::mutex> lock) {
    switch (session_->Enqueue(std::move(pending_), sink_)) {
      case server::EnqueueResult::kQueued:
        held_ = false;
        progress_.Queued();
        lock.unlock();
        StartRead(&raw_read_);
        return;
      case server::EnqueueResult::kFull:
        held_ = true;  // Backpressure: no read until OnQueueSpace.
        return;
      case server::EnqueueResult::kClosed:
        held_ = false;
        Fail(std::move(lock),
             {grpc::StatusCode::UNAVAILABLE,
              "session '" + session_->id() + "' was deleted or the server is stopping"});
        return;
    }
  }

  void Fail(std::unique_lock<std::mutex> lock, grpc::Status status) {
    finish_status_ = std::move(status);
    progress_.EndReads();
    progress_.DropOutstanding();  // Outcomes still due are dropped: the stream is over.
    Advance(std::move(lock));
  }

  // Does what the stream's state machine says next: write the latest ack, arm the coalescing
  // timer, or finish once nothing is left to say.
  void Advance(std::unique_lock<std::mutex> lock) {
    server::StreamProgress::Step step =
        progress_.Next(std::chrono::steady_clock::now(), !finish_status_.ok());
    switch (step.kind) {
      case server::StreamProgress::Step::Kind::kNone:
        return;
      case server::StreamProgress::Step::Kind::kArmTimer: {
        // The previous alarm has fired; destroying the reactor cancels a pending one, whose
        // callback then finds the link detached.
        alarm_ = std::make_unique<grpc::Alarm>();
        const auto deadline =
            std::chrono::system_clock::now() + (step.timer_at - std::chrono::steady_clock::now());
        alarm_->Set(deadline, [link = link_](bool) {
          link->Call([](IngestReactor* reactor) { reactor->OnAckTimer(); });
        });
        return;
      }
      case server::StreamProgress::Step::Kind::kWriteAck:
        write_buffer_.Clear();
        write_buffer_.set_applied_sequence(step.applied_sequence);
        for (const auto& outcome : step.rejections) {
          auto* rejection = write_buffer_.add_rejections();
          rejection->set_sequence(outcome.sequence);
          rejection->set_code(ToGrpcStatus(outcome.status).error_code());
          rejection->set_message(outcome.status.message());
        }
        Serialize(write_buffer_, &raw_write_);
        lock.unlock();
        StartWrite(&raw_write_);
        return;
      case server::StreamProgress::Step::Kind::kFinish: {
        const grpc::Status status = finish_status_;
        lock.unlock();
        Finish(status);
        return;
      }
    }
  }

  server::SessionRegistry* registry_;
  const security::AccessControl* access_;
  const security::Caller caller_;
  const std::string routed_;  // The session header of the call ("" if none).
  const size_t max_message_bytes_;
  const int max_streams_;
  const double rate_;  // Messages per second; 0: no limit.
  double tokens_ = 0.0;
  std::chrono::steady_clock::time_point last_refill_;
  std::shared_ptr<ReactorLink<IngestReactor>> link_;
  std::shared_ptr<Sink> sink_;
  std::shared_ptr<server::Session> session_;
  std::string stream_id_;
  // Touched only between StartRead and its OnReadDone.
  grpc::ByteBuffer raw_read_;
  pb::SensorMessage read_;
  uint64_t messages_read_ = 0;

  std::mutex mutex_;  // Guards everything below.
  server::StreamProgress progress_;
  server::SensorInput pending_;
  bool held_ = false;  // pending_ waits for queue space (backpressure): no read until then.
  std::unique_ptr<grpc::Alarm> alarm_;
  pb::StreamAck write_buffer_;  // The ack in flight, and its bytes.
  grpc::ByteBuffer raw_write_;
  grpc::Status finish_status_;
};

// Fills messages with landmarks up to a size limit; the rest of a map message (pose with
// covariance, counts) fits in a margin kept free.
class LandmarkBudget {
 public:
  explicit LandmarkBudget(size_t limit)
      : budget_(limit > 2 * kMarginBytes ? limit - kMarginBytes : limit / 2) {}
  // Counts a landmark in: false when it would pass the budget. The first always goes in, so
  // that a tiny limit still makes progress.
  bool Take(const pb::Landmark& landmark) {
    bytes_ += landmark.ByteSizeLong() + 4;  // Tag and length of the repeated field.
    return ++taken_ == 1 || bytes_ <= budget_;
  }
  void Reset() { bytes_ = taken_ = 0; }

 private:
  static constexpr size_t kMarginBytes = 1024;
  const size_t budget_;
  size_t bytes_ = 0, taken_ = 0;
};

// An update over `limit` bytes as several: the first keeps everything but the landmarks that
// do not fit; the others carry the rest, each with the first's pose and counts.
std::deque<pb::Update> SplitUpdate(pb::Update update, size_t limit) {
  std::deque<pb::Update> parts;
  if (update.ByteSizeLong() <= limit) {
    parts.push_back(std::move(update));
    return parts;
  }
  google::protobuf::RepeatedPtrField<pb::Landmark> landmarks;
  landmarks.Swap(update.mutable_landmarks());
  pb::Update rest = update;  // What every later part repeats.
  rest.clear_removed_landmarks();
  rest.set_snapshot(false);
  rest.clear_trajectory_revised_from();
  parts.push_back(std::move(update));
  LandmarkBudget budget(limit);
  for (auto& landmark : landmarks) {
    if (!budget.Take(landmark)) {
      parts.push_back(rest);
      budget.Reset();
      budget.Take(landmark);
    }
    *parts.back().add_landmarks() = std::move(landmark);
  }
  for (size_t k = 0; k < parts.size(); ++k) {
    parts[k].set_more_follows(k + 1 < parts.size());
    parts[k].set_final(rest.final() && k + 1 == parts.size());
  }
  return parts;
}

// One watcher: writes the updates of its queue, one at a time, until the final one; an update
// over the message limit goes as several (SplitUpdate).
class WatchReactor : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  WatchReactor(std::shared_ptr<server::Session> session, double min_pose_interval_s,
               size_t max_message_bytes)
      : session_(std::move(session)),
        link_(std::make_shared<ReactorLink<WatchReactor>>(this)),
        max_message_bytes_(max_message_bytes) {
    auto link = link_;
    queue_ = session_->AddWatcher([link] { link->Call([](WatchReactor* r) { r->Next(); }); },
                                  min_pose_interval_s);
    Next();
  }

  void OnWriteDone(bool ok) override {
    std::unique_lock<std::mutex> lock(mutex_);
    writing_ = false;
    if (!ok) {
      FinishLocked(std::move(lock), grpc::Status::CANCELLED);
      return;
    }
    if (wrote_final_) {
      FinishLocked(std::move(lock), grpc::Status::OK);
      return;
    }
    lock.unlock();
    Next();
  }

  void OnCancel() override {
    std::unique_lock<std::mutex> lock(mutex_);
    cancelled_ = true;
    if (!writing_) FinishLocked(std::move(lock), grpc::Status::CANCELLED);
  }

  void OnDone() override {
    link_->Detach();
    session_->RemoveWatcher(queue_);
    delete this;
  }

  // Writes the next queued update if no write is in flight (any thread).
  void Next() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (writing_ || finished_) return;
    if (cancelled_) {
      FinishLocked(std::move(lock), grpc::Status::CANCELLED);
      return;
    }
    if (parts_.empty()) {
      auto update = queue_->TryPop(/*arm=*/true);
      if (!update) return;
      pb::Update message;
      ToProto(*update, &message);
      parts_ = SplitUpdate(std::move(message), max_message_bytes_);
    }
    Serialize(parts_.front(), &raw_buffer_);
    wrote_final_ = parts_.front().final();
    parts_.pop_front();
    writing_ = true;
    lock.unlock();
    StartWrite(&raw_buffer_);
  }

 private:
  void FinishLocked(std::unique_lock<std::mutex> lock, grpc::Status status) {
    if (finished_) return;
    finished_ = true;
    lock.unlock();
    Finish(status);
  }

  std::shared_ptr<server::Session> session_;
  std::shared_ptr<ReactorLink<WatchReactor>> link_;
  std::shared_ptr<server::UpdateQueue> queue_;
  const size_t max_message_bytes_;
  std::mutex mutex_;              // Guards the flags and the buffers while a write is prepared.
  std::deque<pb::Update> parts_;  // Of the update being written, still to write.
  grpc::ByteBuffer raw_buffer_;
  bool writing_ = false;
  bool wrote_final_ = false;
  bool cancelled_ = false;
  bool finished_ = false;
};

class FailedWatch : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  explicit FailedWatch(grpc::Status status) { Finish(status); }
  void OnDone() override { delete this; }
};

class FailedStream : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit FailedStream(grpc::Status status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::Status SlamServiceImpl::FindSession(const grpc::CallbackServerContext& context,
                                          const Caller& caller, security::Permission permission,
                                          const std::string& id,
                                          std::shared_ptr<server::Session>* session) const {
  if (const core::Status valid = server::SessionRegistry::CheckId(id); !valid.ok()) {
    return ToGrpcStatus(valid);
  }
  const grpc::Status route = CheckRoute(RoutedSession(context), id);
  if (!route.ok()) return route;
  *session = registry_->Find(id);
  if (!*session) return {grpc::StatusCode::NOT_FOUND, "no session '" + id + "'"};
  const grpc::Status allowed = access_->Authorize(caller, permission, id, (*session)->owner());
  if (!allowed.ok()) session->reset();
  return allowed;
}

grpc::Status SlamServiceImpl::CheckSessionQuota(const Caller& caller) const {
  const int own_limit = caller.principal->max_sessions;  // -1: the server's.
  if (own_limit < 0 && limits_.max_sessions_per_principal <= 0) return grpc::Status::OK;
  const int limit = own_limit >= 0 ? own_limit : limits_.max_sessions_per_principal;
  int owned = 0;
  for (const auto& session : registry_->List()) owned += session->owner() == caller.principal->name;
  if (owned < limit) return grpc::Status::OK;
  return {grpc::StatusCode::RESOURCE_EXHAUSTED,
          "principal '" + caller.principal->name + "' holds its maximum of " +
              std::to_string(limit) + " sessions (" +
              (own_limit >= 0 ? "its max_sessions" : "--max-sessions-per-principal") + ")"};
}

namespace {

// CreateSession's reactor: finished by the builder thread, which must know of a cancel.
class CreateSessionReactor : public grpc::ServerUnaryReactor {
 public:
  void OnCancel() override { cancelled_ = true; }
  void OnDone() override { delete this; }
  bool cancelled() const { return cancelled_; }

 private:
  std::atomic<bool> cancelled_{false};
};

}  // namespace

JobThread::JobThread()
    : thread_([this] {
        std::unique_lock<std::mutex> lock(mutex_);
        for (;;) {
          changed_.wait(lock, [&] { return stopping_ || !jobs_.empty(); });
          if (jobs_.empty()) return;  // Stopping, and every job has run.
          std::function<void()> job = std::move(jobs_.front());
          jobs_.pop_front();
          lock.unlock();
          job();
          lock.lock();
        }
      }) {}

JobThread::~JobThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_one();
  thread_.join();
}

void JobThread::Post(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.push_back(std::move(job));
  }
  changed_.notify_one();
}

template <typename Request, typename Response>
grpc::ServerUnaryReactor* SlamServiceImpl::Unary(
    Context* context, const char* method, const Bytes* request, Bytes* response,
    grpc::Status (SlamServiceImpl::*handler)(const Context&, const Caller&, const Request&,
                                             Response*)) {
  Caller caller;
  grpc::Status status = access_->Authenticate(*context, method, &caller);
  Request parsed;
  if (status.ok()) status = Parse(*request, "the request", &parsed);
  Response reply;
  if (status.ok()) status = (this->*handler)(*context, caller, parsed, &reply);
  if (status.ok()) status = Serialize(reply, response);
  return FinishUnary(context, status);
}

grpc::Status SlamServiceImpl::CheckCreate(const Context& context, const Caller& caller,
                                          const pb::CreateSessionRequest& request,
                                          core::PipelineOptions* options,
                                          core::PoseEstimate* initial) const {
  if (stopping_) return {grpc::StatusCode::UNAVAILABLE, "server is stopping"};
  grpc::Status status =
      access_->Authorize(caller, security::Permission::kCreate, request.session_id());
  if (status.ok()) status = CheckRoute(RoutedSession(context), request.session_id());
  if (status.ok()) status = ToGrpcStatus(FromProto(request.config(), options));
  if (status.ok()) status = ToGrpcStatus(FromProto(request, initial));
  return status;
}

void SlamServiceImpl::BuildSession(
    std::shared_ptr<Creation> creation, std::function<bool()> cancelled,
    std::function<void(const grpc::Status&, const pb::Session*)> finish) {
  builder_.Post([this, creation, cancelled, answer = std::move(finish)] {
    // Every creation's outcome is audited.
    auto finish = [&](const grpc::Status& status, const pb::Session* session) {
      access_->Audit(creation->caller, creation->request->session_id(), status);
      answer(status, session);
    };
    if (stopping_) {
      finish({grpc::StatusCode::UNAVAILABLE, "server is stopping"}, nullptr);
      return;
    }
    // Creations run one at a time here, so the count cannot change before the session exists.
    if (const grpc::Status quota = CheckSessionQuota(creation->caller); !quota.ok()) {
      finish(quota, nullptr);
      return;
    }
    if (creation->prepare) {
      if (const grpc::Status prepared = creation->prepare(creation.get()); !prepared.ok()) {
        finish(prepared, nullptr);
        return;
      }
    }
    std::shared_ptr<server::Session> session;
    const core::Status created = registry_->Create(
        creation->request->session_id(), creation->options, creation->initial, &session,
        {creation->stored, creation->map, creation->caller.principal->name});
    if (!created.ok()) {
      finish(ToGrpcStatus(created), nullptr);
      return;
    }
    if (cancelled()) {  // The caller gave up: nobody would know of this session.
      registry_->Delete(session->id());
      spdlog::info("session '{}' built after its creation was cancelled: deleted", session->id());
      finish(grpc::Status::CANCELLED, nullptr);
      return;
    }
    const core::StartingMap* map = session->starting_map();
    spdlog::info("session '{}' created ({}{} sessions, {} MiB of memory reserved)", session->id(),
                 map ? std::string(core::MapModeName(map->mode)) + " on a map of " +
                           std::to_string(map->landmarks.size()) + " landmarks; "
                     : std::string(),
                 registry_->List().size(), registry_->reserved_memory_bytes() >> 20);
    pb::Session reply;
    Describe(*session, &reply);
    finish(grpc::Status::OK, &reply);
  });
}

grpc::ServerUnaryReactor* SlamServiceImpl::CreateSession(Context* context, const Bytes* request,
                                                         Bytes* response) {
  auto* reactor = new CreateSessionReactor();
  auto creation = std::make_shared<Creation>();
  auto request_message = std::make_shared<pb::CreateSessionRequest>();
  grpc::Status status = access_->Authenticate(*context, "CreateSession", &creation->caller);
  if (!status.ok()) {
    reactor->Finish(status);
    return reactor;
  }
  status = Parse(*request, "the request", request_message.get());
  if (status.ok()) {
    status = CheckCreate(*context, creation->caller, *request_message, &creation->options,
                         &creation->initial);
  }
  if (status.ok() && (request_message->mode() == pb::SESSION_MODE_LOCALIZATION ||
                      request_message->mode() == pb::SESSION_MODE_CONTINUE)) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              "mode " + pb::SessionMode_Name(request_message->mode()) +
                  " starts from a saved map: use CreateSessionFromMap"};
  }
  if (status.ok() && request_message->relocalize()) {
    status = {grpc::StatusCode::INVALID_ARGUMENT,
              "relocalize is for LOCALIZATION sessions (CreateSessionFromMap)"};
  }
  if (!status.ok()) {
    if (status.error_code() != grpc::StatusCode::PERMISSION_DENIED) {  // Audited already.
      access_->Audit(creation->caller, request_message->session_id(), status);
    }
    reactor->Finish(status);
    return reactor;
  }
  storage::v1::StoredSession stored;
  *stored.mutable_request() = *request_message;
  stored.set_owner(creation->caller.principal->name);
  creation->stored = stored.SerializeAsString();
  creation->request = std::move(request_message);
  // Built on the builder thread; the reply goes from there.
  BuildSession(
      creation, [reactor] { return reactor->cancelled(); },
      [reactor, response](const grpc::Status& status, const pb::Session* session) {
        reactor->Finish(status.ok() ? Serialize(*session, response) : status);
      });
  return reactor;
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetSession(Context* context, const Bytes* request,
                                                      Bytes* response) {
  return Unary(context, "GetSession", request, response, &SlamServiceImpl::DoGetSession);
}

grpc::ServerUnaryReactor* SlamServiceImpl::ListSessions(Context* context, const Bytes* request,
                                                        Bytes* response) {
  return Unary(context, "ListSessions", request, response, &SlamServiceImpl::DoListSessions);
}

grpc::ServerUnaryReactor* SlamServiceImpl::DeleteSession(Context* context, const Bytes* request,
                                                         Bytes* response) {
  return Unary(context, "DeleteSession", request, response, &SlamServiceImpl::DoDeleteSession);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetMap(Context* context, const Bytes* request,
                                                  Bytes* response) {
  return Unary(context, "GetMap", request, response, &SlamServiceImpl::DoGetMap);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetPose(Context* context, const Bytes* request,
                                                   Bytes* response) {
  return Unary(context, "GetPose", request, response, &SlamServiceImpl::DoGetPose);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetStats(Context* context, const Bytes* request,
                                                    Bytes* response) {
  return Unary(context, "GetStats", request, response, &SlamServiceImpl::DoGetStats);
}

grpc::ServerUnaryReactor* SlamServiceImpl::GetTrajectory(Context* context, const Bytes* request,
                                                         Bytes* response) {
  return Unary(context, "GetTrajectory", request, response, &SlamServiceImpl::DoGetTrajectory);
}

grpc::Status SlamServiceImpl::DoGetSession(const Context& context, const Caller& caller,
                                           const pb::GetSessionRequest& request,
                                           pb::Session* response) {
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kRead, request.session_id(), &session);
  if (status.ok()) Describe(*session, response);
  return status;
}

grpc::Status SlamServiceImpl::DoListSessions(const Context&, const Caller& caller,
                                             const pb::ListSessionsRequest&,
                                             pb::ListSessionsResponse* response) {
  for (const auto& session : registry_->List()) {  // Only those the caller may read.
    if (access_->Permits(caller, security::Permission::kRead, session->id(), session->owner())) {
      Describe(*session, response->add_sessions());
    }
  }
  return grpc::Status::OK;
}

grpc::Status SlamServiceImpl::DoDeleteSession(const Context& context, const Caller& caller,
                                              const pb::DeleteSessionRequest& request,
                                              pb::DeleteSessionResponse*) {
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kDelete, request.session_id(), &session);
  if (status.error_code() == grpc::StatusCode::PERMISSION_DENIED) return status;  // Audited.
  // Closing joins the session's worker after it drains its queue: bounded by the queue size.
  if (status.ok()) status = ToGrpcStatus(registry_->Delete(request.session_id()));
  access_->Audit(caller, request.session_id(), status);
  if (status.ok()) spdlog::info("session '{}' deleted", request.session_id());
  return status;
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* SlamServiceImpl::StreamSensors(
    Context* context) {
  Caller caller;
  const grpc::Status status = access_->Authenticate(*context, "StreamSensors", &caller);
  if (!status.ok()) return new FailedStream(status);
  return new IngestReactor(registry_, limits_, access_, std::move(caller), RoutedSession(*context));
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* SlamServiceImpl::Watch(Context* context,
                                                                   const Bytes* bytes) {
  Caller caller;
  grpc::Status status = access_->Authenticate(*context, "Watch", &caller);
  if (!status.ok()) return new FailedWatch(status);
  pb::WatchRequest request;
  status = Parse(*bytes, "the request", &request);
  if (!status.ok()) return new FailedWatch(status);
  std::shared_ptr<server::Session> session;
  status =
      FindSession(*context, caller, security::Permission::kRead, request.session_id(), &session);
  if (!status.ok()) return new FailedWatch(status);
  const double rate = request.max_pose_rate_hz();
  if (!std::isfinite(rate) || rate < 0.0) {
    return new FailedWatch(
        {grpc::StatusCode::INVALID_ARGUMENT, "max_pose_rate_hz must be >= 0 (0: every step)"});
  }
  return new WatchReactor(std::move(session), rate > 0.0 ? 1.0 / rate : 0.0,
                          limits_.max_message_bytes);
}

grpc::Status SlamServiceImpl::DoGetMap(const Context& context, const Caller& caller,
                                       const pb::GetMapRequest& request,
                                       pb::MapResponse* response) {
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kRead, request.session_id(), &session);
  if (!status.ok()) return status;
  const server::SessionSnapshot snapshot = session->Snapshot();
  DescribeEstimate(snapshot.estimate.time, snapshot.estimate.pose, snapshot.applied_messages,
                   response);
  const auto& landmarks = snapshot.estimate.landmarks;
  const size_t total = landmarks.size();
  const size_t from = std::min<size_t>(request.from_index(), total);
  const size_t wanted = request.max_landmarks() == 0 ? total : request.max_landmarks();
  LandmarkBudget budget(limits_.max_message_bytes);
  for (size_t k = from; k < total && k - from < wanted; ++k) {
    pb::Landmark out;
    ToProto(landmarks[k], &out);
    if (!budget.Take(out)) break;  // The rest on the next page.
    *response->add_landmarks() = std::move(out);
  }
  response->set_total_landmarks(static_cast<uint32_t>(total));
  response->set_first_index(static_cast<uint32_t>(from));
  return grpc::Status::OK;
}

grpc::Status SlamServiceImpl::DoGetPose(const Context& context, const Caller& caller,
                                        const pb::GetPoseRequest& request,
                                        pb::PoseResponse* response) {
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kRead, request.session_id(), &session);
  if (!status.ok()) return status;
  const server::SessionSummary summary = session->Summary();
  DescribeEstimate(summary.robot_time, summary.pose, summary.applied_messages, response);
  return grpc::Status::OK;
}

grpc::Status SlamServiceImpl::DoGetTrajectory(const Context& context, const Caller& caller,
                                              const pb::GetTrajectoryRequest& request,
                                              pb::TrajectoryResponse* response) {
  constexpr int kMaxPage = 20000;  // About 1 MB: well inside the message size limit.
  if (request.max_poses() < 0) {
    return {grpc::StatusCode::INVALID_ARGUMENT,
            "max_poses must be >= 0, got " + std::to_string(request.max_poses())};
  }
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kRead, request.session_id(), &session);
  if (!status.ok()) return status;
  const int page_size =
      request.max_poses() == 0 ? kMaxPage : std::min(request.max_poses(), kMaxPage);
  const server::TrajectoryPage page =
      session->Trajectory(request.from_index(), static_cast<size_t>(page_size));
  response->set_first_index(page.first_index);
  response->set_oldest_index(page.oldest_index);
  response->set_total(page.total);
  for (const auto& pose : page.poses) {
    auto* out = response->add_poses();
    out->set_robot_time(pose.robot_time);
    ToProto(pose.pose, out->mutable_pose());
    out->set_robot_id(static_cast<uint32_t>(pose.robot_id));
  }
  return grpc::Status::OK;
}

grpc::Status SlamServiceImpl::DoGetStats(const Context& context, const Caller& caller,
                                         const pb::GetStatsRequest& request,
                                         pb::StatsResponse* response) {
  std::shared_ptr<server::Session> session;
  grpc::Status status =
      FindSession(context, caller, security::Permission::kRead, request.session_id(), &session);
  if (!status.ok()) return status;
  ToProto(session->Stats(), response);
  return grpc::Status::OK;
}

}  // namespace rsp::server::api
