#include "server/api/watch_reactor.h"

#include <grpcpp/alarm.h>

#include <algorithm>
#include <chrono>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "server/api/landmark_budget.h"
#include "server/api/raw_calls.h"
#include "server/api/reactor_link.h"
#include "server/api/session_conversion.h"

namespace rsp::server {

namespace pb = ::rsp::v1;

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
  rest.clear_passed_poses();  // The first part carries them.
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

namespace {

using EncodedParts = std::vector<std::pair<std::string, bool>>;

// An update's messages as bytes, each with whether it is the final one.
EncodedParts Encode(const SessionUpdate& update, size_t limit) {
  pb::Update message;
  ToProto(update, &message);
  EncodedParts parts;
  for (const pb::Update& part : SplitUpdate(std::move(message), limit)) {
    parts.emplace_back(part.SerializeAsString(), part.final());
  }
  return parts;
}

// The update's messages, encoded once for every watcher holding the same copy of it.
EncodedParts EncodeShared(const SessionUpdate& update, size_t limit) {
  if (!update.encoded) return Encode(update, limit);
  EncodedUpdate& shared = *update.encoded;
  std::lock_guard<std::mutex> lock(shared.mutex);
  if (!shared.made) {
    shared.parts = Encode(update, limit);
    shared.conflated_updates = update.conflated_updates;
    shared.max_message_bytes = limit;
    shared.made = true;
  }
  if (shared.conflated_updates != update.conflated_updates || shared.max_message_bytes != limit) {
    return Encode(update, limit);  // This watcher's copy says otherwise.
  }
  return shared.parts;
}

// One watcher: writes the updates of its queue, one at a time, until the final one; an update
// over the message limit goes as several (SplitUpdate). Paced (max_update_rate_hz), an update
// takes a token from a bucket refilled at the rate and holding kBurst: a source at the rate with
// jitter is not delayed (a strict interval would ratchet to its latest phase). Out of tokens, it
// waits on an alarm without looking at the queue (which then wakes nobody but for the final
// update, which goes at once), and writes what gathered meanwhile as one update.
class WatchReactor : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr double kBurst = 2.0;  // Updates a paced watcher may send back to back.

  WatchReactor(std::shared_ptr<server::Session> session, const WatchOptions& options)
      : session_(std::move(session)),
        link_(std::make_shared<ReactorLink<WatchReactor>>(this)),
        max_message_bytes_(options.max_message_bytes),
        rate_hz_(options.max_update_rate_hz) {
    auto link = link_;
    queue_ = session_->AddWatcher([link] { link->Call([](WatchReactor* r) { r->Next(); }); },
                                  options.min_pose_interval_s, options.every_pose);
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
    if (next_part_ == parts_.size()) {
      const bool paced = rate_hz_ > 0.0;
      if (paced && !RefillLocked() && !queue_->final_queued()) return;
      auto update = paced ? queue_->TryPopMerged(/*arm=*/true) : queue_->TryPop(/*arm=*/true);
      if (!update) return;
      parts_ = EncodeShared(*update, max_message_bytes_);
      next_part_ = 0;
      if (paced) tokens_ -= 1.0;
    }
    const auto& [bytes, last] = parts_[next_part_++];
    grpc::Slice slice(bytes);
    raw_buffer_ = grpc::ByteBuffer(&slice, 1);
    wrote_final_ = last;
    writing_ = true;
    lock.unlock();
    StartWrite(&raw_buffer_);
  }

 private:
  // Adds the tokens earned since the last refill; true when one is there to take, else the
  // alarm is armed (one at a time) to call Next() when it will be.
  bool RefillLocked() {
    const Clock::time_point now = Clock::now();
    tokens_ = std::min(
        kBurst, tokens_ + rate_hz_ * std::chrono::duration<double>(now - refilled_at_).count());
    refilled_at_ = now;
    if (tokens_ >= 1.0) return true;
    if (alarm_armed_) return false;
    alarm_armed_ = true;
    // The previous alarm has fired; destroying the reactor cancels a pending one, whose
    // callback then finds the link detached.
    alarm_ = std::make_unique<grpc::Alarm>();
    const auto deadline = std::chrono::system_clock::now() +
                          std::chrono::duration_cast<std::chrono::system_clock::duration>(
                              std::chrono::duration<double>((1.0 - tokens_) / rate_hz_));
    alarm_->Set(deadline, [link = link_](bool) {
      link->Call([](WatchReactor* reactor) {
        {
          std::lock_guard<std::mutex> lock(reactor->mutex_);
          reactor->alarm_armed_ = false;
        }
        reactor->Next();
      });
    });
    return false;
  }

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
  const double rate_hz_;  // Paced: updates per second; 0: every update as it comes.
  std::mutex mutex_;      // Guards the flags and the buffers while a write is prepared.
  EncodedParts parts_;    // Of the update being written,
  size_t next_part_ = 0;  // the next to write.
  grpc::ByteBuffer raw_buffer_;
  bool writing_ = false;
  bool wrote_final_ = false;
  bool cancelled_ = false;
  bool finished_ = false;
  double tokens_ = kBurst;  // Paced: updates that may start now (the bucket).
  Clock::time_point refilled_at_ = Clock::now();
  std::unique_ptr<grpc::Alarm> alarm_;
  bool alarm_armed_ = false;
};

class FailedWatch : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  explicit FailedWatch(grpc::Status status) { Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ServerWriteReactor<grpc::ByteBuffer>* StartWatch(std::shared_ptr<Session> session,
                                                       const WatchOptions& options) {
  return new WatchReactor(std::move(session), options);
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* RefuseWatch(grpc::Status status) {
  return new FailedWatch(std::move(status));
}

}  // namespace rsp::server
