#ifndef RSP_SERVER_SESSION_UPDATE_QUEUE_H_
#define RSP_SERVER_SESSION_UPDATE_QUEUE_H_

#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <unordered_map>

#include "server/session/session_types.h"

namespace rsp::server {

// One watcher's bounded queue of updates. Push never blocks: when the queue is full the new
// update is merged into the newest queued one (latest pose wins, landmark changes merged) and
// counted as conflated, so a slow watcher costs the producer O(update), never a wait.
// Thread-safe: one producer (the session worker) and one consumer (the watcher's writer).
class UpdateQueue {
 public:
  // keep_passed_poses: a merge keeps the merged updates' poses (WatchRequest.every_pose).
  static constexpr size_t kMaxPassedPoses = 10000;
  explicit UpdateQueue(int capacity, bool keep_passed_poses = false)
      : capacity_(capacity), keep_passed_poses_(keep_passed_poses) {}

  // Called (outside the queue's lock) when an update arrives for a consumer that found the queue
  // empty with TryPop(arm = true). Set once, before the queue is shared.
  void set_listener(std::function<void()> listener) { listener_ = std::move(listener); }

  // Queues or merges `update`; returns true when the armed consumer, or any consumer for the
  // final update, must be woken (call Wake() once no other lock is held).
  bool Push(SessionUpdate update);
  void Wake() const;

  // The oldest update, or nothing; with arm = true an empty queue arms the listener.
  std::optional<SessionUpdate> TryPop(bool arm);
  // Every queued update merged into one (each merged one counted as conflated), or nothing.
  std::optional<SessionUpdate> TryPopMerged(bool arm);
  // The final update is queued: a paced consumer sends it without waiting for its rate.
  bool final_queued() const;

  uint64_t conflated() const;
  int size() const;

 private:
  std::optional<SessionUpdate> PopFrontLocked(bool arm);
  // Merges `update` into `into` (queue_.back(), or one popped update); back_slots_ indexes
  // into's landmarks by id, built when the first landmark update merges into it, so a merge
  // costs O(update), never O(queued landmarks).
  void MergeInto(SessionUpdate* into, SessionUpdate&& update);

  const int capacity_;
  const bool keep_passed_poses_;
  std::function<void()> listener_;
  mutable std::mutex mutex_;  // Guards everything below.
  std::deque<SessionUpdate> queue_;
  std::unordered_map<int64_t, size_t> back_slots_;
  bool back_indexed_ = false;
  bool armed_ = false;
  bool final_queued_ = false;
  uint64_t conflated_ = 0;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_UPDATE_QUEUE_H_
