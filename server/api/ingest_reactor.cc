#include "server/api/ingest_reactor.h"

#include <grpcpp/alarm.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <mutex>

#include "proto/conversion.h"
#include "server/api/raw_calls.h"
#include "server/api/reactor_link.h"
#include "server/api/service_context.h"
#include "server/api/session_conversion.h"
#include "server/session/stream_progress.h"

namespace rsp::server {
namespace {

using proto::ToGrpcStatus;

// Acks are coalesced: at most one per stream per interval while data flows (each costs a write
// on both ends), at once when the client has finished sending.
constexpr auto kAckInterval = std::chrono::milliseconds(20);

// One sensor stream. Thread-safety: gRPC reactions and session callbacks (worker thread) meet
// under mutex_, which guards progress_ (the stream's ack state machine, server/session/
// stream_progress.h, tested under ThreadSanitizer) and the held input. StartRead runs under it
// (gRPC never runs a read's reaction inline), so no read starts after Finish: gRPC may have
// ended the call then, and a late read would make it run OnDone twice. StartWrite and Finish
// run after it is released (the state machine keeps them apart).
class IngestReactor : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  IngestReactor(server::SessionRegistry* registry, const ServiceLimits& limits,
                const AccessControl* access, RateBuckets* rate_buckets, Caller caller,
                std::string routed)
      : registry_(registry),
        access_(access),
        caller_(std::move(caller)),
        routed_(std::move(routed)),
        max_message_bytes_(limits.max_message_bytes),
        max_streams_(limits.max_streams_per_session),
        rate_buckets_(rate_buckets),
        rate_(caller_.principal->max_messages_per_second >= 0.0
                  ? caller_.principal->max_messages_per_second
                  : limits.max_messages_per_second),
        link_(std::make_shared<ReactorLink<IngestReactor>>(this)),
        sink_(std::make_shared<Sink>(link_)),
        progress_(kAckInterval) {
    StartRead(&raw_read_);  // Nothing else can touch the stream yet.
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
    if (session_ && !stream_released_) session_->CloseStream();
    delete this;
  }

  // Worker thread: consecutive inputs' outcomes, taken under one lock (one ack for a batch).
  void OnOutcomes(const std::vector<server::InputOutcome>& outcomes) {
    std::unique_lock<std::mutex> lock(mutex_);
    for (const server::InputOutcome& outcome : outcomes) {
      if (outcome.unacknowledged) {  // Unacknowledged: the client resends it on a new stream.
        Fail(std::move(lock), ToGrpcStatus(outcome.status));
        return;
      }
      progress_.Outcome(outcome);
    }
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
    void OnOutcome(const server::InputOutcome& outcome) override { OnOutcomes({outcome}); }
    void OnOutcomes(const std::vector<server::InputOutcome>& outcomes) override {
      link_->Call([&](IngestReactor* reactor) { reactor->OnOutcomes(outcomes); });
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
      Fail(std::move(lock), NoSession(*registry_, id));
      return;
    }
    grpc::Status allowed = access_->Authorize(caller_, Permission::kStream, id, session->owner());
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
    progress_.Opened(session_->LastSequence(stream_id_));  // Where the client resumes.
    ReadNext(lock);
    Advance(std::move(lock));
  }

  void Submit() {
    std::unique_lock<std::mutex> lock(mutex_);
    pending_.clear();
    const bool batch = read_.payload_case() == pb::SensorMessage::kBatch;
    const int inputs = batch ? read_.batch().inputs_size() : 1;
    if (const core::Status size = batch ? CheckBatchSize(read_) : core::Status::Ok(); !size.ok()) {
      // Its sequence numbers cannot be placed: nothing after it would be in step.
      Fail(std::move(lock),
           {grpc::StatusCode::INVALID_ARGUMENT, "stream '" + stream_id_ + "', " + size.message()});
      return;
    }
    // A refusal of the whole message is one per input it numbers: the stream stays in step.
    const auto refuse = [&](int count, bool unrecorded, const core::Status& why) {
      pending_.resize(static_cast<size_t>(count));
      for (int k = 0; k < count; ++k) {
        server::SensorInput& input = pending_[static_cast<size_t>(k)];
        input.stream_id = stream_id_;
        input.sequence = read_.sequence() + static_cast<uint64_t>(k);
        input.unrecorded = unrecorded;
        input.rejected = why;
      }
    };
    const size_t bytes = raw_read_.Length();
    if (read_.sequence() == 0) {
      // Numbered from nothing: one refusal.
      refuse(1, /*unrecorded=*/true, core::Status::InvalidArgument("sequence must be >= 1"));
    } else if (!rate_buckets_->Take(session_->id(), caller_.principal->name, rate_,
                                    RateBuckets::Clock::now(), inputs)) {
      // Not journaled: the client may send it again later.
      refuse(inputs, /*unrecorded=*/true,
             core::Status::ResourceExhausted(fmt::format(
                 "message {} ({} input(s)) is over the limit of {:g} inputs per second into "
                 "session '{}' from principal '{}' (all its streams together)",
                 read_.sequence(), inputs, rate_, session_->id(), caller_.principal->name)));
    } else if (bytes > max_message_bytes_) {
      refuse(inputs, /*unrecorded=*/false,
             core::Status::ResourceExhausted(
                 "message " + std::to_string(read_.sequence()) + " is " + std::to_string(bytes) +
                 " bytes, over the server's limit of " + std::to_string(max_message_bytes_)));
    } else if (batch) {
      // Its size was checked above: no error for the batch as a whole.
      (void)BatchFromProto(read_, stream_id_, session_->options(), session_->durable(), &pending_);
    } else {
      pending_.emplace_back();
      server::SensorInput& input = pending_.back();
      input.rejected = FromProto(read_, stream_id_, session_->options(), &input);
      if (input.rejected.ok() && session_->durable()) input.wire = ToBytes(raw_read_);
    }
    if (!batch) pending_[0].digest = Digest(raw_read_);
    Enqueue(std::move(lock));
  }

  // Hands pending_ to the session; reads on once it is queued.
  void Enqueue(std::unique_lock<std::mutex> lock) {
    const size_t inputs = pending_.size();
    switch (session_->Enqueue(&pending_, sink_)) {
      case server::EnqueueResult::kQueued:
        held_ = false;
        progress_.Queued(static_cast<int64_t>(inputs));
        ReadNext(lock);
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

  // Reads the next message unless the stream has finished (or is cancelled: OnCancel may have
  // finished it while this thread was parsing).
  void ReadNext(const std::unique_lock<std::mutex>& held) {
    (void)held;  // Proof that mutex_ is held.
    if (!finished_) StartRead(&raw_read_);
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
        for (const auto& [first, last] : step.skipped) {
          auto* range = write_buffer_.add_skipped();
          range->set_first(first);
          range->set_last(last);
        }
        Serialize(write_buffer_, &raw_write_);
        lock.unlock();
        StartWrite(&raw_write_);
        return;
      case server::StreamProgress::Step::Kind::kFinish: {
        const grpc::Status status = finish_status_;
        // The stream's slot is free before the client hears the end (OnDone may come much
        // later on a loaded server): a client that opens its next stream at once is not
        // refused as over --max-streams-per-session.
        if (session_ && !stream_released_) {
          stream_released_ = true;
          session_->CloseStream();
        }
        finished_ = true;
        lock.unlock();
        Finish(status);
        return;
      }
    }
  }

  server::SessionRegistry* registry_;
  const AccessControl* access_;
  const Caller caller_;
  const std::string routed_;  // The session header of the call ("" if none).
  const size_t max_message_bytes_;
  const int max_streams_;
  RateBuckets* rate_buckets_;
  bool stream_released_ = false;  // Its session's stream count was given back (at kFinish).
  const double rate_;             // Messages per second; 0: no limit.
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
  std::vector<server::SensorInput> pending_;  // The message's inputs (a batch's, or itself).
  bool held_ = false;      // pending_ waits for queue space (backpressure): no read until then.
  bool finished_ = false;  // Finish was called: no operation may start after it.
  std::unique_ptr<grpc::Alarm> alarm_;
  pb::StreamAck write_buffer_;  // The ack in flight, and its bytes.
  grpc::ByteBuffer raw_write_;
  grpc::Status finish_status_;
};

class FailedStream : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit FailedStream(grpc::Status status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StartIngest(
    const ServiceContext& service, Caller caller, std::string routed) {
  return new IngestReactor(service.registry, service.limits, service.access, service.rate_buckets,
                           std::move(caller), std::move(routed));
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* RefuseIngest(grpc::Status status) {
  return new FailedStream(std::move(status));
}

}  // namespace rsp::server
