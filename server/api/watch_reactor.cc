#include "server/api/watch_reactor.h"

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
// over the message limit goes as several (SplitUpdate).
class WatchReactor : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  WatchReactor(std::shared_ptr<server::Session> session, double min_pose_interval_s,
               bool every_pose, size_t max_message_bytes)
      : session_(std::move(session)),
        link_(std::make_shared<ReactorLink<WatchReactor>>(this)),
        max_message_bytes_(max_message_bytes) {
    auto link = link_;
    queue_ = session_->AddWatcher([link] { link->Call([](WatchReactor* r) { r->Next(); }); },
                                  min_pose_interval_s, every_pose);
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
      auto update = queue_->TryPop(/*arm=*/true);
      if (!update) return;
      parts_ = EncodeShared(*update, max_message_bytes_);
      next_part_ = 0;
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
  std::mutex mutex_;      // Guards the flags and the buffers while a write is prepared.
  EncodedParts parts_;    // Of the update being written,
  size_t next_part_ = 0;  // the next to write.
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

}  // namespace

grpc::ServerWriteReactor<grpc::ByteBuffer>* StartWatch(std::shared_ptr<Session> session,
                                                       double min_pose_interval_s, bool every_pose,
                                                       size_t max_message_bytes) {
  return new WatchReactor(std::move(session), min_pose_interval_s, every_pose, max_message_bytes);
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* RefuseWatch(grpc::Status status) {
  return new FailedWatch(std::move(status));
}

}  // namespace rsp::server
