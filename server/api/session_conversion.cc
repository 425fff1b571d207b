#include "server/api/session_conversion.h"

#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/team_config.h"
#include "server/session/stream_sequences.h"

namespace rsp::server {

core::Status FromProto(const pb::SensorMessage& message, const std::string& stream_id,
                       const core::PipelineOptions& options, SensorInput* input) {
  input->stream_id = stream_id;
  input->sequence = message.sequence();
  input->robot_id = static_cast<int>(message.robot_id());
  const double time = message.time();
  switch (message.payload_case()) {
    case pb::SensorMessage::kOdometry:
      input->payload = core::OdometryPose{time, proto::FromProto(message.odometry().pose())};
      return core::Status::Ok();
    case pb::SensorMessage::kControl:
      input->payload = core::ControlInput{time, {message.control().u0(), message.control().u1()}};
      return core::Status::Ok();
    case pb::SensorMessage::kScan:
      input->payload = proto::FromProto(message.scan(), time);
      return core::Status::Ok();
    case pb::SensorMessage::kObservations: {
      core::ObservationSet set;
      RSP_RETURN_IF_ERROR(proto::FromProto(
          message.observations(), time, options.observation_noise.Covariance(options.laser), &set));
      input->payload = std::move(set);
      return core::Status::Ok();
    }
    case pb::SensorMessage::kEndOfInput:
      input->payload = core::EndOfInput{time};
      return core::Status::Ok();
    case pb::SensorMessage::kRobotSightings: {
      const auto& sightings = message.robot_sightings().sightings();
      if (sightings.empty() || sightings.size() > kMaxRobotSightingsPerMessage) {
        return core::Status::InvalidArgument("robot_sightings must hold 1 to " +
                                             std::to_string(kMaxRobotSightingsPerMessage) +
                                             " sightings, got " + std::to_string(sightings.size()));
      }
      RobotSightings set;
      set.time = time;
      for (const pb::RobotSighting& sighting : sightings) {
        set.sightings.push_back({time, input->robot_id, static_cast<int>(sighting.robot_id()),
                                 sighting.range(), sighting.bearing()});
      }
      input->payload = std::move(set);
      return core::Status::Ok();
    }
    case pb::SensorMessage::kJoinTeam: {
      const pb::TeamRobot& robot = message.join_team();
      if (robot.has_config()) {
        return core::Status::InvalidArgument(
            "join_team.config: a robot joining a running team takes the session's config (a "
            "robot's own config is given at creation, in TeamConfig.robots)");
      }
      TeamJoin join;
      join.time = time;
      join.unknown_start = robot.unknown_start();
      RSP_RETURN_IF_ERROR(proto::FromProto(robot.initial_pose(), robot.initial_covariance(),
                                           "join_team.initial", &join.start));
      input->payload = join;
      return core::Status::Ok();
    }
    case pb::SensorMessage::kOpen:
      return core::Status::InvalidArgument("a stream is opened once, by its first message");
    case pb::SensorMessage::kBatch:
      return core::Status::InvalidArgument("a batch's inputs cannot be batches");
    case pb::SensorMessage::PAYLOAD_NOT_SET:
      break;
  }
  return core::Status::InvalidArgument("sensor message " + std::to_string(message.sequence()) +
                                       " has no payload");
}

core::Status CheckBatchSize(const pb::SensorMessage& message) {
  const int inputs = message.batch().inputs_size();
  if (inputs >= 1 && inputs <= kMaxBatchInputs) return core::Status::Ok();
  return core::Status::InvalidArgument("message " + std::to_string(message.sequence()) +
                                       ": a batch holds 1 to " + std::to_string(kMaxBatchInputs) +
                                       " inputs, got " + std::to_string(inputs));
}

core::Status BatchFromProto(const pb::SensorMessage& message, const std::string& stream_id,
                            const core::PipelineOptions& options, bool keep_wire,
                            std::vector<SensorInput>* inputs) {
  inputs->clear();
  RSP_RETURN_IF_ERROR(CheckBatchSize(message));
  const auto& batch = message.batch().inputs();
  inputs->resize(static_cast<size_t>(batch.size()));
  pb::SensorMessage alone;
  std::string bytes;
  for (int k = 0; k < batch.size(); ++k) {
    const pb::SensorMessage& item = batch[k];
    SensorInput& input = (*inputs)[static_cast<size_t>(k)];
    alone = item;
    alone.set_sequence(message.sequence() + static_cast<uint64_t>(k));
    alone.set_robot_id(message.robot_id());
    alone.SerializeToString(&bytes);
    MessageDigest digest;
    digest.Add(bytes);
    input.digest = digest.value();
    std::string refusal;
    if (item.sequence() != 0 || item.robot_id() != 0) {
      refusal =
          "sets its own sequence or robot_id: a batch's inputs take the batch's (numbered "
          "on from its sequence)";
    } else if (item.payload_case() == pb::SensorMessage::kJoinTeam) {
      refusal = "is a join_team: a robot joins a team by a message of its own, not in a batch";
    }
    if (!refusal.empty()) {
      input.stream_id = stream_id;
      input.sequence = alone.sequence();
      input.robot_id = static_cast<int>(alone.robot_id());
      input.rejected =
          core::Status::InvalidArgument("input " + std::to_string(k) + " of batch " +
                                        std::to_string(message.sequence()) + " " + refusal);
      continue;
    }
    input.rejected = FromProto(alone, stream_id, options, &input);
    if (input.rejected.ok() && keep_wire) input.wire = std::move(bytes);
  }
  return core::Status::Ok();
}

core::Status TeamFromProto(const pb::CreateSessionRequest& request,
                           std::shared_ptr<const core::TeamSetup>* team) {
  team->reset();
  if (!request.has_team()) return core::Status::Ok();
  if (request.has_initial_pose() || request.initial_covariance_size() > 0) {
    return core::Status::InvalidArgument(
        "initial_pose and initial_covariance are for one robot: a team's robots each have "
        "theirs in team.robots");
  }
  if (request.mode() == pb::SESSION_MODE_LOCALIZATION ||
      request.mode() == pb::SESSION_MODE_CONTINUE) {
    return core::Status::InvalidArgument("a team session maps: it starts from no saved map");
  }
  auto setup = std::make_shared<core::TeamSetup>();
  RSP_RETURN_IF_ERROR(proto::FromProto(request.team(), request.config(), setup.get()));
  *team = std::move(setup);
  return core::Status::Ok();
}

namespace {

void ToProto(const RobotState& robot, pb::RobotState* out) {
  out->set_robot_id(static_cast<uint32_t>(robot.robot_id));
  out->set_robot_time(robot.robot_time);
  proto::ToProto(robot.pose, out->mutable_pose());
  out->set_own_frame(robot.own_frame);
}

void ToProto(const core::TeamMerge& merge, pb::TeamMergeEvent* out) {
  out->set_robot_id(static_cast<uint32_t>(merge.robot));
  out->set_robot_time(merge.time);
  out->set_evidence(merge.evidence);
  proto::ToProto(merge.team_T_own, out->mutable_team_t_own());
  proto::ToProto(merge.pose, out->mutable_pose());
  out->set_sigma_m(merge.sigma_m);
  out->set_sigma_rad(merge.sigma_rad);
  out->set_landmarks(merge.landmarks);
  out->set_rms_residual_m(merge.rms_residual_m);
}

void ToTeamStatus(const TeamStats& team, pb::TeamStatus* out) {
  for (const RobotState& robot : team.robots) ToProto(robot, out->add_robots());
  for (const core::TeamMerge& merge : team.merges) ToProto(merge, out->add_merges());
  const core::TeamCounts& c = team.counts;
  out->set_robot_sightings(static_cast<uint64_t>(c.robot_sightings));
  out->set_sightings_applied(static_cast<uint64_t>(c.applied));
  out->set_sightings_rejected_by_gate(static_cast<uint64_t>(c.rejected_by_gate));
  out->set_sightings_out_of_time(static_cast<uint64_t>(c.out_of_time));
  out->set_sightings_repeated(static_cast<uint64_t>(c.repeated));
  out->set_sightings_uncertain_heading(static_cast<uint64_t>(c.uncertain_heading));
  out->set_sightings_unmerged(static_cast<uint64_t>(c.unmerged));
  out->set_merge_searches(static_cast<uint64_t>(c.merge_searches));
  out->set_merges_refused(static_cast<uint64_t>(c.merges_refused));
  out->set_merges_too_uncertain(static_cast<uint64_t>(c.merges_too_uncertain));
  out->set_frame_links(static_cast<uint64_t>(c.frame_links));
  out->set_last_merge_refusal(team.last_merge_refusal);
}

}  // namespace

void ToProto(const SessionUpdate& update, pb::Update* out) {
  out->Clear();
  out->set_robot_time(update.robot_time);
  out->set_applied_messages(update.applied_messages);
  out->set_snapshot(update.snapshot);
  proto::ToProto(update.pose, out->mutable_pose());
  for (const auto& landmark : update.landmarks) proto::ToProto(landmark, out->add_landmarks());
  for (const int64_t id : update.removed_landmarks) out->add_removed_landmarks(id);
  out->set_conflated_updates(update.conflated_updates);
  for (const TimedPose& pose : update.passed_poses) {
    pb::TimedPose* passed = out->add_passed_poses();
    passed->set_robot_time(pose.robot_time);
    proto::ToProto(pose.pose, passed->mutable_pose());
    passed->set_robot_id(static_cast<uint32_t>(pose.robot_id));
  }
  out->set_final(update.final);
  if (update.trajectory_revised_from) {
    out->set_trajectory_revised_from(*update.trajectory_revised_from);
  }
  if (update.consistency) {
    proto::ToProto(*update.consistency, out->mutable_consistency());
  }
  out->set_robot_id(static_cast<uint32_t>(update.robot_id));
  out->set_own_frame(update.own_frame);
  for (const RobotState& robot : update.robots) ToProto(robot, out->add_robots());
  for (const core::TeamMerge& merge : update.merges) ToProto(merge, out->add_merges());
}

void ToProto(const SessionStats& stats, pb::StatsResponse* out) {
  using proto::ToProto;  // The core types' conversions, beside this file's own.
  const std::pair<const char*, const core::StageTime*> stages[] = {
      {"extraction", &stats.stage_times.extraction},
      {"prediction", &stats.stage_times.prediction},
      {"association", &stats.stage_times.association},
      {"update", &stats.stage_times.update},
      {"maintenance", &stats.stage_times.maintenance},
      {"worker_odometry", &stats.worker_odometry},
      {"worker_scan", &stats.worker_scan}};
  for (const auto& [name, stage] : stages) {
    auto* times = out->add_stages();
    times->set_stage(name);
    times->set_count(static_cast<uint64_t>(stage->count));
    times->set_mean_ms(stage->mean_s() * 1e3);
    times->set_max_ms(stage->max_s * 1e3);
    for (const double bound : core::kStageHistogramUpperMs) times->add_bucket_upper_ms(bound);
    for (const int64_t count : stage->histogram)
      times->add_bucket_counts(static_cast<uint64_t>(count));
  }
  out->set_applied_messages(stats.applied_messages);
  out->set_rejected_messages(stats.rejected_messages);
  out->set_skipped_sequences(stats.skipped_sequences);
  out->set_duplicate_messages(stats.duplicate_messages);
  out->set_scans(static_cast<uint64_t>(stats.counts.scans));
  out->set_odometry(static_cast<uint64_t>(stats.counts.odometry + stats.counts.controls));
  out->set_observations(static_cast<uint64_t>(stats.counts.observations));
  out->set_queue_depth(stats.queue_depth);
  out->set_queue_capacity(stats.queue_capacity);
  out->set_watchers(stats.watchers);
  out->set_conflated_updates(stats.conflated_updates);
  out->set_landmarks(stats.landmarks);
  out->set_matched_observations(static_cast<uint64_t>(stats.counts.matched));
  out->set_landmarks_promoted(static_cast<uint64_t>(stats.maintenance.promoted));
  out->set_tentative_dropped(static_cast<uint64_t>(stats.maintenance.dropped_tentative));
  out->set_landmarks_dropped(static_cast<uint64_t>(stats.maintenance.dropped_confirmed));
  out->set_landmarks_merged(static_cast<uint64_t>(stats.maintenance.merged));
  out->set_largest_merge_correction_m(stats.maintenance.largest_merge_correction_m);
  out->set_landmark_merges_refused(static_cast<uint64_t>(stats.maintenance.merges_refused));
  out->set_revisit_searches(static_cast<uint64_t>(stats.revisits.searches));
  out->set_revisits_recognised(static_cast<uint64_t>(stats.revisits.recognised));
  out->set_revisits_refused(static_cast<uint64_t>(stats.revisits.refused_ambiguous));
  out->set_largest_revisit_correction_m(stats.revisits.largest_correction_m);
  if (stats.effective_sample_size) out->set_effective_sample_size(*stats.effective_sample_size);
  if (stats.pose_particles) out->set_pose_particles(*stats.pose_particles);
  if (stats.relocalization) ToProto(*stats.relocalization, out->mutable_localization());
  ToProto(stats.consistency, out->mutable_consistency());
  if (stats.calibration) ToProto(*stats.calibration, out->mutable_calibration());
  out->set_skipped_updates(static_cast<uint64_t>(stats.skipped_updates));
  out->set_trajectory_revisions(stats.trajectory_revisions);
  out->set_landmarks_refused_at_cap(static_cast<uint64_t>(stats.maintenance.refused_at_cap));
  out->set_out_of_range_observations(static_cast<uint64_t>(stats.counts.out_of_range_observations));
  out->set_time_gaps(static_cast<uint64_t>(stats.counts.time_gaps));
  out->set_fused_detections(static_cast<uint64_t>(stats.counts.fused_detections));
  out->set_storage_failure(stats.storage_failure);
  if (stats.team) ToTeamStatus(*stats.team, out->mutable_team());
}

void Describe(const Session& session, pb::Session* out) {
  out->set_session_id(session.id());
  proto::ToProto(session.options(), out->mutable_config());
  proto::ToProto(session.initial().pose, out->mutable_initial_pose());
  const SessionSummary summary = session.Summary();
  out->set_applied_messages(summary.applied_messages);
  out->set_robot_time(summary.robot_time);
  out->set_landmarks(summary.confirmed_landmarks);
  out->set_owner(session.owner());
  if (const core::TeamSetup* team = session.team()) proto::ToProto(*team, out->mutable_team());
  if (const core::StartingMap* map = session.starting_map()) {
    out->set_mode(map->mode == core::MapMode::kLocalization ? pb::SESSION_MODE_LOCALIZATION
                  : map->mode == core::MapMode::kContinue   ? pb::SESSION_MODE_CONTINUE
                                                            : pb::SESSION_MODE_MAPPING);
    out->set_relocalize(map->pose_unknown);
  } else {
    out->set_mode(pb::SESSION_MODE_MAPPING);
  }
}

}  // namespace rsp::server
