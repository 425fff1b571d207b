#include "server/session/update_queue.h"

#include <algorithm>
#include <unordered_map>

namespace rsp::server {

bool UpdateQueue::Push(SessionUpdate update) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (static_cast<int>(queue_.size()) < capacity_ || queue_.empty()) {
    queue_.push_back(std::move(update));
  } else {
    Merge(&queue_.back(), std::move(update));
    ++conflated_;
  }
  queue_.back().conflated_updates = conflated_;
  const bool wake = armed_;
  armed_ = false;
  return wake;
}

void UpdateQueue::Wake() const {
  if (listener_) listener_();
}

std::optional<SessionUpdate> UpdateQueue::TryPop(bool arm) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (queue_.empty()) {
    armed_ = arm;
    return std::nullopt;
  }
  SessionUpdate update = std::move(queue_.front());
  queue_.pop_front();
  return update;
}

uint64_t UpdateQueue::conflated() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return conflated_;
}

int UpdateQueue::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(queue_.size());
}

void UpdateQueue::Merge(SessionUpdate* into, SessionUpdate&& update) {
  into->robot_time = update.robot_time;
  into->applied_messages = update.applied_messages;
  into->pose = update.pose;
  into->final = into->final || update.final;
  std::unordered_map<int64_t, size_t> slot;
  for (size_t k = 0; k < into->landmarks.size(); ++k) slot[into->landmarks[k].id] = k;
  for (auto& landmark : update.landmarks) {
    const int64_t id = landmark.id;
    auto& removed = into->removed_landmarks;
    removed.erase(std::remove(removed.begin(), removed.end(), id), removed.end());
    const auto it = slot.find(id);
    if (it != slot.end()) {
      into->landmarks[it->second] = std::move(landmark);
    } else {
      slot[id] = into->landmarks.size();
      into->landmarks.push_back(std::move(landmark));
    }
  }
  for (const int64_t id : update.removed_landmarks) {
    const auto it = slot.find(id);
    if (it != slot.end()) {
      into->landmarks.erase(into->landmarks.begin() + static_cast<long>(it->second));
      slot.clear();
      for (size_t k = 0; k < into->landmarks.size(); ++k) slot[into->landmarks[k].id] = k;
    }
    // A snapshot lists the whole map, so a removal after it needs no mention.
    if (!into->snapshot) into->removed_landmarks.push_back(id);
  }
}

}  // namespace rsp::server
