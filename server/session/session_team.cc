// A session hosting a team of robots (core::TeamPipeline): each input goes to its robot, robot
// sightings join two robots, and the team's counts and health are its robots' together.
#include <spdlog/spdlog.h>

#include <limits>
#include <type_traits>

#include "server/session/session.h"

namespace rsp::server {

core::Status Session::DispatchTeam(const SensorInput& input) {
  const int r = input.robot_id;
  const core::SlamPipeline& robot = team_->robot(r);
  const double time_before = robot.time();
  const int64_t gaps_before = robot.counts().time_gaps;
  const size_t merges_before = team_->merges().size();
  const int64_t refusals_before = team_->counts().merges_refused;
  const core::Status status = std::visit(
      [&](const auto& payload) {
        using T = std::decay_t<decltype(payload)>;
        if constexpr (std::is_same_v<T, core::OdometryPose>) {
          return team_->AddOdometry(r, payload);
        } else if constexpr (std::is_same_v<T, core::ControlInput>) {
          return team_->AddControl(r, payload);
        } else if constexpr (std::is_same_v<T, core::LaserScan>) {
          return team_->AddScan(r, payload);
        } else if constexpr (std::is_same_v<T, core::ObservationSet>) {
          return team_->AddObservations(r, payload);
        } else if constexpr (std::is_same_v<T, RobotSightings>) {
          // Each sighting on its own: the first refusal is the input's outcome, with how many
          // of its sightings were applied before and after it.
          core::Status first = core::Status::Ok();
          int refused = 0;
          for (core::RobotSighting sighting : payload.sightings) {
            sighting.time = payload.time;
            sighting.observer = r;
            const core::Status applied = team_->AddRobotSighting(sighting);
            if (!applied.ok() && refused++ == 0) first = applied;
          }
          if (first.ok() || payload.sightings.size() == 1) return first;
          return core::Status{first.code(),
                              std::to_string(refused) + " of " +
                                  std::to_string(payload.sightings.size()) +
                                  " robot sightings refused, the first: " + first.message()};
        } else if constexpr (std::is_same_v<T, TeamJoin>) {
          return core::Status::Ok();  // Join's.
        } else {
          return team_->Finish(r);
        }
      },
      input.payload);
  if (robot.counts().time_gaps > gaps_before) {
    spdlog::warn(
        "session '{}': robot {}'s time jumped from {:.3f} s to {:.3f} s, confirmed by {} "
        "inputs: taken as a gap (the inputs before the confirmation were rejected)",
        id_, r, time_before, robot.time(), options_.time_jump_confirmations);
  }
  for (size_t k = merges_before; k < team_->merges().size(); ++k) {
    const core::TeamMerge& merge = team_->merges()[k];
    spdlog::info(
        "session '{}': robot {} merged into the team's frame at its time {:.3f} s by {}: its "
        "frame at ({:.3f}, {:.3f}, {:.4f} rad), its pose ({:.3f}, {:.3f}, {:.4f} rad), sigma "
        "{:.3f} m, {:.4f} rad",
        id_, merge.robot, merge.time, merge.evidence, merge.team_T_own.x, merge.team_T_own.y,
        merge.team_T_own.theta, merge.pose.x, merge.pose.y, merge.pose.theta, merge.sigma_m,
        merge.sigma_rad);
  }
  if (team_->counts().merges_refused > refusals_before) {
    spdlog::info("session '{}': a merge of robot {}'s frame refused: {}", id_, r,
                 team_->last_merge_refusal());
  }
  return status;
}

core::Status Session::Join(int robot, const TeamJoin& join) {
  if (!team_) {
    return core::Status::InvalidArgument(
        "join_team: robots join a team session (CreateSessionRequest.team); this one estimates "
        "one robot");
  }
  if (robot < team_->robot_count()) {
    return {core::StatusCode::kAlreadyExists,
            "join_team: robot " + std::to_string(robot) + " is in the team already"};
  }
  if (robot > team_->robot_count()) {
    return core::Status::InvalidArgument("join_team: robot " + std::to_string(robot) +
                                         " cannot join; the next robot's id is " +
                                         std::to_string(team_->robot_count()));
  }
  int r = -1;
  RSP_RETURN_IF_ERROR(team_->AddRobot(join.start, join.unknown_start, &r));
  joined_.push_back(join);
  input_robot_ = r;  // Its start is what is published.
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    MakeRoomForRobots();
  }
  spdlog::info(
      "session '{}': robot {} joined the team at its time {:.3f} s, {} ({:.3f}, {:.3f}, "
      "{:.4f} rad)",
      id_, r, join.time,
      join.unknown_start ? "its start unknown, mapping alone from" : "starting at",
      join.start.pose.x, join.start.pose.y, join.start.pose.theta);
  return core::Status::Ok();
}

void Session::MakeRoomForRobots() {
  const size_t robots = static_cast<size_t>(team_->robot_count());
  for (int r = static_cast<int>(summary_.robots.size()); r < team_->robot_count(); ++r) {
    summary_.robots.push_back(TeamRobot(r));
  }
  newest_poses_.resize(robots);
  for (Watcher& watcher : watchers_) {  // A new robot's first pose goes to every watcher.
    watcher.last_robot_time.resize(robots, -std::numeric_limits<double>::infinity());
    watcher.behind.resize(robots, false);
  }
  const auto now = TimeCollator<QueuedInput>::Clock::now();
  while (collator_->robots() < team_->robot_count()) collator_->AddRobot(now);
  team_robots_ = team_->robot_count();
}

RobotState Session::TeamRobot(int r) const {
  return {r, team_->robot(r).time(), team_->pose(r), !team_->merged(r)};
}

void Session::CopyTeamStats() {
  core::StageTimes times;
  core::PipelineCounts counts;
  core::MapMaintenanceCounts maintenance;
  int64_t skipped = 0;
  const core::ConsistencyReport* worst = nullptr;
  int worst_robot = 0;
  for (int r = 0; r < team_->robot_count(); ++r) {
    const core::SlamPipeline& robot = team_->robot(r);
    times.Merge(robot.stage_times());
    counts += robot.counts();
    maintenance += robot.maintenance_counts();
    skipped += robot.skipped_updates();
    if (!worst || robot.consistency().state > worst->state) {
      worst = &robot.consistency();
      worst_robot = r;
    }
  }
  stage_times_ = times;
  counts_ = counts;
  maintenance_counts_ = maintenance;
  skipped_updates_ = skipped;
  consistency_ = *worst;
  consistency_.reason = "robot " + std::to_string(worst_robot) + ": " + worst->reason;
  // Every step: the merges are copied only when there is a new one (they only grow), the
  // robots come from the summary when the stats are read.
  TeamStats& stats = team_stats_ ? *team_stats_ : team_stats_.emplace();
  if (stats.merges.size() != team_->merges().size()) stats.merges = team_->merges();
  stats.counts = team_->counts();
  stats.last_merge_refusal = team_->last_merge_refusal();
  stats.held_inputs = static_cast<int>(collator_->held());
  stats.reordered_inputs = collator_->reordered();
}

}  // namespace rsp::server
