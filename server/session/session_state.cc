// The session's whole state as bytes, for snapshots and restores (the data directory).
#include <pthread.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <type_traits>

#include "server/session/session.h"
#include "server/session/trajectory_codec.h"

namespace rsp::server {

void Session::TakeSnapshot() {
  std::string state;
  if (SaveState(&state)) journal_->Snapshot(std::move(state));
}

bool Session::SaveState(std::string* state) const {
  core::StateWriter out;
  out.Put<uint32_t>(core::kStateLayout);
  if (team_) {  // The robots that joined, to be joined again before the team's state is read.
    out.Put<uint64_t>(joined_.size());
    for (const TeamJoin& join : joined_) {
      out.Put(join.time);
      out.Put(join.start.pose);
      out.PutMatrix(join.start.covariance);
      out.Put<uint8_t>(join.unknown_start);
    }
  }
  if (team_ ? !team_->SaveState(&out) : !pipeline_->SaveState(&out)) return false;
  out.Put(published_corrections_);
  std::lock_guard<std::mutex> lock(state_mutex_);
  sequences_.SaveLast(&out);
  out.Put(applied_);
  out.Put(rejected_);
  out.Put(duplicates_);
  out.Put(trajectory_forgotten_);
  PutTrajectory(trajectory_, &out);
  sequences_.SaveRecent(&out);
  *state = out.Take();
  return true;
}

core::Status Session::LoadState(const std::string& state) {
  core::StateReader in(state);
  uint32_t version = 0;
  if (!in.Get(&version) || version < core::kOldestStateLayout || version > core::kStateLayout) {
    return core::Status::InvalidArgument(
        "session snapshot layout version " + std::to_string(version) + " is not one this server " +
        "reads (" + std::to_string(core::kOldestStateLayout) + " to " +
        std::to_string(core::kStateLayout) + "): written by another release");
  }
  in.set_layout(version);  // An older snapshot lacks the parts added since; they start empty.
  // Into a new pipeline: a load that fails half way leaves this session as it was.
  std::unique_ptr<core::SlamPipeline> pipeline;
  std::unique_ptr<core::TeamPipeline> team;
  std::vector<TeamJoin> joined;
  if (team_setup_) {
    uint64_t joins = 0;
    if (in.layout() >= 7 && !in.GetCount(&joins, 13 * sizeof(double))) {
      return in.Error("team joins");
    }
    joined.resize(joins);
    for (TeamJoin& join : joined) {
      uint8_t unknown = 0;
      if (!in.Get(&join.time) || !in.Get(&join.start.pose) ||
          !in.GetMatrix(&join.start.covariance) || !in.Get(&unknown)) {
        return in.Error("team join");
      }
      join.unknown_start = unknown != 0;
    }
    RSP_RETURN_IF_ERROR(
        core::TeamPipeline::Create(options_, team_setup_->starts, &team, team_setup_->options));
    for (const TeamJoin& join : joined) {
      int r = -1;
      RSP_RETURN_IF_ERROR(team->AddRobot(join.start, join.unknown_start, &r));
    }
    RSP_RETURN_IF_ERROR(team->LoadState(&in));
  } else {
    RSP_RETURN_IF_ERROR(core::SlamPipeline::Create(options_, initial_, &pipeline,
                                                   map_ ? *map_ : core::StartingMap{}));
    RSP_RETURN_IF_ERROR(pipeline->LoadState(&in));
  }
  int64_t corrections = 0;
  StreamSequences sequences;
  if (!in.Get(&corrections) || !sequences.LoadLast(&in)) return in.Error("session streams");
  uint64_t applied = 0, rejected = 0, duplicates = 0, forgotten = 0;
  if (!in.Get(&applied) || !in.Get(&rejected) || !in.Get(&duplicates) || !in.Get(&forgotten)) {
    return in.Error("session counts");
  }
  std::deque<TimedPose> trajectory;
  if (in.layout() >= 9) {
    if (!GetTrajectory(&in, &trajectory)) return in.Error("session trajectory");
  } else {  // Pose by pose, each value as it is in memory.
    uint64_t poses = 0;
    if (!in.GetCount(&poses, 4 * sizeof(double))) return in.Error("session counts");
    for (uint64_t k = 0; k < poses; ++k) {
      TimedPose pose;
      if (!in.Get(&pose.robot_time) || !in.Get(&pose.pose) || !in.Get(&pose.robot_id)) {
        return in.Error("session trajectory");
      }
      trajectory.push_back(pose);
    }
  }
  if (in.layout() >= 4 && !sequences.LoadRecent(&in)) return in.Error("session stream digests");
  if (!in.done()) return in.Error("end");

  pipeline_ = std::move(pipeline);
  team_ = std::move(team);
  joined_ = std::move(joined);
  published_corrections_ = corrections;
  // What was published is the pipeline's map as it stands: every applied input was published.
  published_tentative_.clear();
  std::lock_guard<std::mutex> lock(state_mutex_);
  landmarks_.clear();
  summary_.confirmed_landmarks = 0;
  for (const auto& landmark : team_ ? team_->landmarks() : pipeline_->confirmed_landmarks()) {
    landmarks_[landmark.id] = landmark;
    ++summary_.confirmed_landmarks;
  }
  if (team_) {
    team_->TakeLandmarkChanges();  // Published above.
    published_merges_ = team_->merges().size();
    MakeRoomForRobots();
    for (int r = 0; r < team_->robot_count(); ++r) summary_.robots[r] = TeamRobot(r);
  }
  for (const auto& landmark : TentativeLandmarks()) {
    landmarks_[landmark.id] = landmark;
    published_tentative_[landmark.id] = landmark;
  }
  summary_.pose = lead().pose();
  summary_.robot_time = lead().time();
  summary_.applied_messages = applied;
  sequences_ = std::move(sequences);
  applied_ = applied;
  rejected_ = rejected;
  duplicates_ = duplicates;
  trajectory_ = std::move(trajectory);
  RememberNewestPoses();
  trajectory_forgotten_ = forgotten;
  CopyPipelineStats();
  return core::Status::Ok();
}

}  // namespace rsp::server
