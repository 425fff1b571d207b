#include "server/session/update_queue.h"

#include <algorithm>
#include <unordered_map>

namespace rsp::server {
namespace {

void UpsertRobot(RobotState robot, std::vector<RobotState>* robots) {
  for (RobotState& kept : *robots) {
    if (kept.robot_id == robot.robot_id) {
      if (robot.robot_time >= kept.robot_time) kept = std::move(robot);
      return;
    }
  }
  robots->push_back(std::move(robot));
}

}  // namespace

bool UpdateQueue::Push(SessionUpdate update) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (static_cast<int>(queue_.size()) < capacity_ || queue_.empty()) {
    queue_.push_back(std::move(update));
    back_indexed_ = false;
  } else {
    MergeInto(&queue_.back(), std::move(update));
    ++conflated_;
  }
  queue_.back().conflated_updates = conflated_;
  final_queued_ = final_queued_ || queue_.back().final;
  const bool wake = armed_ || queue_.back().final;
  armed_ = false;
  return wake;
}

void UpdateQueue::Wake() const {
  if (listener_) listener_();
}

std::optional<SessionUpdate> UpdateQueue::TryPop(bool arm) {
  std::lock_guard<std::mutex> lock(mutex_);
  return PopFrontLocked(arm);
}

std::optional<SessionUpdate> UpdateQueue::TryPopMerged(bool arm) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::optional<SessionUpdate> update = PopFrontLocked(arm);
  if (!update) return update;
  back_indexed_ = false;  // back_slots_ now indexes `update`.
  for (; !queue_.empty(); queue_.pop_front()) {
    MergeInto(&*update, std::move(queue_.front()));
    ++conflated_;
  }
  back_indexed_ = false;
  update->conflated_updates = conflated_;
  return update;
}

std::optional<SessionUpdate> UpdateQueue::PopFrontLocked(bool arm) {
  if (queue_.empty()) {
    armed_ = arm;
    return std::nullopt;
  }
  SessionUpdate update = std::move(queue_.front());
  queue_.pop_front();
  if (queue_.empty()) back_indexed_ = false;
  return update;
}

bool UpdateQueue::final_queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return final_queued_;
}

uint64_t UpdateQueue::conflated() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return conflated_;
}

int UpdateQueue::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(queue_.size());
}

void UpdateQueue::MergeInto(SessionUpdate* into, SessionUpdate&& update) {
  into->encoded.reset();  // Merged, it is this watcher's own.

  if (keep_passed_poses_) {
    auto& passed = into->passed_poses;
    passed.push_back({into->robot_time, into->pose.pose, into->robot_id});
    passed.insert(passed.end(), update.passed_poses.begin(), update.passed_poses.end());
    if (passed.size() > kMaxPassedPoses) {
      passed.erase(passed.begin(), passed.end() - static_cast<ptrdiff_t>(kMaxPassedPoses));
    }
  }
  if (into->robot_id != update.robot_id || !update.robots.empty()) {
    // A team's robots: the one this update replaces stays in `robots`, at its latest.
    UpsertRobot({into->robot_id, into->robot_time, into->pose, into->own_frame}, &into->robots);
    for (RobotState& robot : update.robots) UpsertRobot(std::move(robot), &into->robots);
  }
  into->robot_id = update.robot_id;
  into->own_frame = update.own_frame;
  // The update's own robot is its pose; `robots` holds the others.
  auto& robots = into->robots;
  robots.erase(std::remove_if(robots.begin(), robots.end(),
                              [&](const RobotState& r) { return r.robot_id == into->robot_id; }),
               robots.end());
  into->merges.insert(into->merges.end(), update.merges.begin(), update.merges.end());
  into->robot_time = update.robot_time;
  into->applied_messages = update.applied_messages;
  into->pose = update.pose;
  into->final = into->final || update.final;
  if (update.consistency) into->consistency = std::move(update.consistency);
  if (update.trajectory_revised_from) {
    into->trajectory_revised_from =
        std::min(into->trajectory_revised_from.value_or(*update.trajectory_revised_from),
                 *update.trajectory_revised_from);
  }
  if (update.landmarks.empty() && update.removed_landmarks.empty()) return;  // A pose.
  auto& landmarks = into->landmarks;
  if (!back_indexed_) {
    back_slots_.clear();
    for (size_t k = 0; k < landmarks.size(); ++k) back_slots_[landmarks[k].id] = k;
    back_indexed_ = true;
  }
  // Removals queued for the back update: only those it lists, so a re-added id is rare and a
  // linear erase over them is cheap.
  auto& removed = into->removed_landmarks;
  for (auto& landmark : update.landmarks) {
    const int64_t id = landmark.id;
    if (!removed.empty())
      removed.erase(std::remove(removed.begin(), removed.end(), id), removed.end());
    const auto it = back_slots_.find(id);
    if (it != back_slots_.end()) {
      landmarks[it->second] = std::move(landmark);
    } else {
      back_slots_[id] = landmarks.size();
      landmarks.push_back(std::move(landmark));
    }
  }
  for (const int64_t id : update.removed_landmarks) {
    const auto it = back_slots_.find(id);
    if (it != back_slots_.end()) {
      // Swap with the last landmark: O(1), the order of a delta's landmarks means nothing.
      const size_t slot = it->second;
      back_slots_.erase(it);
      if (slot + 1 != landmarks.size()) {
        landmarks[slot] = std::move(landmarks.back());
        back_slots_[landmarks[slot].id] = slot;
      }
      landmarks.pop_back();
    }
    // A snapshot lists the whole map, so a removal after it needs no mention.
    if (!into->snapshot) removed.push_back(id);
  }
}

}  // namespace rsp::server
