// The session's estimate as its watchers and readers see it: what changed per step, the
// published map and trajectory, the watchers' queues (session.h has the lock contract).
#include <pthread.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <type_traits>

#include "server/session/session.h"

namespace rsp::server {

namespace {

bool SameLandmark(const core::LandmarkEstimate& a, const core::LandmarkEstimate& b) {
  return a.position == b.position && a.covariance == b.covariance && a.status == b.status &&
         a.sightings == b.sightings;
}

}  // namespace

std::vector<core::LandmarkEstimate> Session::TentativeLandmarks() const {
  if (!team_) return pipeline_->tentative_landmarks();
  // Each merged robot's candidates, in the team's frame; an unmerged robot's (and its own map)
  // stay in its frame, unpublished. Robots number their candidates alike (-1, -2, ...): robot
  // r's -k is published as -k * kMaxRobots - r, one id per candidate of the team.
  std::vector<core::LandmarkEstimate> out;
  for (int r = 0; r < team_->robot_count(); ++r) {
    if (!team_->merged(r)) continue;
    for (core::LandmarkEstimate& landmark : team_->robot(r).tentative_landmarks()) {
      landmark.id = landmark.id * core::TeamPipeline::kMaxRobots - r;
      out.push_back(std::move(landmark));
    }
  }
  return out;
}

void Session::CollectLandmarkChanges(SessionUpdate* update) {
  if (team_) {
    const core::LandmarkChanges changes = team_->TakeLandmarkChanges();
    if (changes.all) {
      update->landmarks = team_->landmarks();
    } else {
      for (const int64_t id : changes.changed) {
        if (auto landmark = team_->landmark(id)) update->landmarks.push_back(*landmark);
      }
    }
    update->removed_landmarks = changes.removed;
    // Candidates change at a robot's correction only (and a merge comes with one).
    int64_t corrections = 0;
    for (int r = 0; r < team_->robot_count(); ++r) {
      corrections += team_->robot(r).counts().corrections;
    }
    if (corrections != published_corrections_) {
      published_corrections_ = corrections;
      CollectTentativeChanges(update);
    }
    return;
  }
  const core::LandmarkChanges changes = pipeline_->TakeLandmarkChanges();
  if (changes.all) {
    update->landmarks = pipeline_->confirmed_landmarks();
  } else {
    for (const int64_t id : changes.changed) {
      if (auto landmark = pipeline_->landmark(id)) update->landmarks.push_back(*landmark);
    }
    update->landmarks.insert(update->landmarks.end(), changes.given.begin(), changes.given.end());
  }
  update->removed_landmarks = changes.removed;
  CollectTentativeChanges(update);
}

void Session::CollectTentativeChanges(SessionUpdate* update) {
  std::unordered_map<int64_t, core::LandmarkEstimate> tentative;
  for (auto& landmark : TentativeLandmarks()) {
    const auto it = published_tentative_.find(landmark.id);
    if (it == published_tentative_.end() || !SameLandmark(it->second, landmark)) {
      update->landmarks.push_back(landmark);
    }
    tentative.emplace(landmark.id, std::move(landmark));
  }
  for (const auto& [id, landmark] : published_tentative_) {
    if (!tentative.count(id)) update->removed_landmarks.push_back(id);
  }
  published_tentative_.swap(tentative);
}

void Session::ApplyToPublishedMap(const SessionUpdate& update) {
  for (const auto& landmark : update.landmarks) {
    const auto [it, added] = landmarks_.insert_or_assign(landmark.id, landmark);
    summary_.confirmed_landmarks += added && landmark.status == core::LandmarkStatus::kConfirmed;
  }
  for (const int64_t id : update.removed_landmarks) {
    const auto it = landmarks_.find(id);
    if (it == landmarks_.end()) continue;
    summary_.confirmed_landmarks -= it->second.status == core::LandmarkStatus::kConfirmed;
    landmarks_.erase(it);
  }
}

uint64_t Session::ReviseTrajectory(const core::TrajectoryRevision& revision) {
  // Times never decrease along the trajectory: the first revised pose by binary search.
  const auto first =
      std::lower_bound(trajectory_.begin(), trajectory_.end(), revision.from_time,
                       [](const TimedPose& pose, double time) { return pose.robot_time < time; });
  const uint64_t index = trajectory_forgotten_ + static_cast<uint64_t>(first - trajectory_.begin());
  ++trajectory_revisions_;
  trajectory_.erase(first, trajectory_.end());
  for (const auto& [key, pose] : revision.poses) {
    if (key.time < revision.from_time) continue;
    trajectory_.push_back({key.time, pose, key.robot_id});
  }
  RememberNewestPoses();
  return index;
}

void Session::RememberNewestPoses() {
  newest_poses_.assign(newest_poses_.size(), std::nullopt);
  size_t found = 0;
  for (auto it = trajectory_.rbegin(); it != trajectory_.rend() && found < newest_poses_.size();
       ++it) {
    const auto r = static_cast<size_t>(it->robot_id);
    if (r < newest_poses_.size() && !newest_poses_[r]) {
      newest_poses_[r] = *it;
      ++found;
    }
  }
}

void Session::Publish(bool final) {
  SessionUpdate update;
  update.final = final;
  std::optional<core::TrajectoryRevision> revision;
  if (team_) {
    const RobotState robot = TeamRobot(input_robot_);
    update.robot_id = robot.robot_id;
    update.robot_time = robot.robot_time;
    update.pose = robot.pose;
    update.own_frame = robot.own_frame;
    // Any robot's step, sighting or merge may move the team's map: its change set says what.
    CollectLandmarkChanges(&update);
    const auto& merges = team_->merges();
    update.merges.assign(merges.begin() + static_cast<ptrdiff_t>(published_merges_), merges.end());
    published_merges_ = merges.size();
    revision = team_->TakeTrajectoryRevision();
  } else {
    update.pose = pipeline_->pose();
    update.robot_time = pipeline_->time();
    // Landmarks change only when a correction ran or the past was revised (a smoother's last
    // optimization runs without one); between scans an update is a pose.
    revision = pipeline_->TakeTrajectoryRevision();
    const int64_t corrections = pipeline_->counts().corrections;
    if (corrections != published_corrections_ || revision) {
      published_corrections_ = corrections;
      CollectLandmarkChanges(&update);
    }
  }

  std::vector<std::shared_ptr<UpdateQueue>> wake;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    update.applied_messages = applied_;
    summary_.applied_messages = applied_;  // Published together with the estimate it produced.
    summary_.robot_time = update.robot_time;
    summary_.pose = update.pose;
    summary_.robot_id = update.robot_id;
    if (team_) {
      // Every robot: a step of one moves the others' estimates too (a sighting, a landmark they
      // share), and GetPose gives the estimate as it stands (O(1) per robot).
      for (int r = 0; r < team_->robot_count(); ++r) summary_.robots[r] = TeamRobot(r);
    }
    ApplyToPublishedMap(update);
    if (revision) update.trajectory_revised_from = ReviseTrajectory(*revision);
    // A step that changed neither the robot's time nor its pose (a rejected input, say) adds
    // nothing.
    const core::Pose2& pose = update.pose.pose;
    std::optional<TimedPose>& newest = newest_poses_[update.robot_id];
    if (!newest || newest->robot_time != update.robot_time || newest->pose.x != pose.x ||
        newest->pose.y != pose.y || newest->pose.theta != pose.theta) {
      trajectory_.push_back({update.robot_time, pose, update.robot_id});
      newest = trajectory_.back();
      if (trajectory_.size() > limits_.max_trajectory_poses) {
        trajectory_.pop_front();
        ++trajectory_forgotten_;
      }
    }
    const int64_t recoveries = consistency_.recoveries;
    if (CopyPipelineStats()) update.consistency = consistency_;
    if (consistency_.recoveries != recoveries) {
      spdlog::info(
          "session {}: a run of rejected sightings: pose covariance inflated (recovery {}, {} "
          "sightings rejected so far)",
          id_, consistency_.recoveries, consistency_.rejected_sightings);
    }
    if (update.consistency) {
      spdlog::info("session {}: estimate {}: {}", id_, core::HealthStateName(consistency_.state),
                   consistency_.reason);
    }
    final_published_ = final_published_ || final;
    const bool pose_only = update.landmarks.empty() && update.removed_landmarks.empty() &&
                           !update.trajectory_revised_from && !update.consistency &&
                           update.merges.empty() && !final;
    const int r = update.robot_id;
    if (watchers_.size() > 1) update.encoded = std::make_shared<EncodedUpdate>();
    for (auto& watcher : watchers_) {
      if (pose_only &&
          update.robot_time < watcher.last_robot_time[r] + watcher.min_pose_interval_s) {
        watcher.behind[r] = true;
        continue;
      }
      watcher.last_robot_time[r] = update.robot_time;
      watcher.behind[r] = false;
      if (watcher.queue->Push(update)) wake.push_back(watcher.queue);
    }
  }
  if (deferring_wakes_) {
    deferred_wakes_.insert(deferred_wakes_.end(), wake.begin(), wake.end());
    return;
  }
  for (const auto& watcher : wake) watcher->Wake();
}

void Session::SendSkippedPoses() {
  std::vector<std::shared_ptr<UpdateQueue>> wake;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    for (int r = 0; r < static_cast<int>(std::max<size_t>(1, summary_.robots.size())); ++r) {
      SessionUpdate update{};  // The published pose, alone.
      if (team_setup_) {
        const RobotState& robot = summary_.robots[r];
        update.robot_id = r;
        update.robot_time = robot.robot_time;
        update.pose = robot.pose;
        update.own_frame = robot.own_frame;
      } else {
        update.robot_time = summary_.robot_time;
        update.pose = summary_.pose;
      }
      update.applied_messages = summary_.applied_messages;
      for (auto& watcher : watchers_) {
        if (!watcher.behind[r]) continue;
        watcher.behind[r] = false;
        watcher.last_robot_time[r] = update.robot_time;
        if (watcher.queue->Push(update)) wake.push_back(watcher.queue);
      }
    }
  }
  for (const auto& watcher : wake) watcher->Wake();
}

std::shared_ptr<UpdateQueue> Session::AddWatcher(std::function<void()> listener,
                                                 double min_pose_interval_s, bool every_pose) {
  auto watcher = std::make_shared<UpdateQueue>(limits_.watcher_queue_capacity, every_pose);
  watcher->set_listener(std::move(listener));
  std::lock_guard<std::mutex> lock(state_mutex_);
  SessionUpdate snapshot;
  snapshot.snapshot = true;
  snapshot.robot_time = summary_.robot_time;
  snapshot.applied_messages = summary_.applied_messages;
  snapshot.pose = summary_.pose;
  snapshot.landmarks = PublishedLandmarks();
  snapshot.final = final_published_;
  snapshot.consistency = consistency_;
  snapshot.robots = summary_.robots;
  snapshot.robot_id = summary_.robot_id;
  if (!summary_.robots.empty()) snapshot.own_frame = summary_.robots[summary_.robot_id].own_frame;
  if (team_stats_) snapshot.merges = team_stats_->merges;
  const double time = snapshot.robot_time;
  const size_t robots = std::max<size_t>(1, summary_.robots.size());
  watcher->Push(std::move(snapshot));
  watchers_.push_back({watcher, min_pose_interval_s, std::vector<double>(robots, time),
                       std::vector<bool>(robots, false)});
  return watcher;
}

std::vector<core::LandmarkEstimate> Session::PublishedLandmarks() const {
  std::vector<core::LandmarkEstimate> out;
  out.reserve(landmarks_.size());
  // Confirmed (positive ids) first, then tentative (ids -1, -2, ...: oldest first).
  for (auto it = landmarks_.lower_bound(0); it != landmarks_.end(); ++it) {
    out.push_back(it->second);
  }
  for (auto it = std::make_reverse_iterator(landmarks_.lower_bound(0)); it != landmarks_.rend();
       ++it) {
    out.push_back(it->second);
  }
  return out;
}

void Session::RemoveWatcher(const std::shared_ptr<UpdateQueue>& watcher) {
  std::lock_guard<std::mutex> lock(state_mutex_);
  const auto it = std::find_if(watchers_.begin(), watchers_.end(),
                               [&](const Watcher& w) { return w.queue == watcher; });
  if (it == watchers_.end()) return;
  retired_conflated_ += watcher->conflated();
  watchers_.erase(it);
}

}  // namespace rsp::server
