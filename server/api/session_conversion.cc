#include "server/api/session_conversion.h"

#include "proto/conversion.h"

namespace rsp::server::api {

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
    case pb::SensorMessage::kOpen:
      return core::Status::InvalidArgument("a stream is opened once, by its first message");
    case pb::SensorMessage::PAYLOAD_NOT_SET:
      break;
  }
  return core::Status::InvalidArgument("sensor message " + std::to_string(message.sequence()) +
                                       " has no payload");
}

void ToProto(const SessionUpdate& update, pb::Update* out) {
  out->Clear();
  out->set_robot_time(update.robot_time);
  out->set_applied_messages(update.applied_messages);
  out->set_snapshot(update.snapshot);
  proto::ToProto(update.pose, out->mutable_pose());
  for (const auto& landmark : update.landmarks) proto::ToProto(landmark, out->add_landmarks());
  for (const int64_t id : update.removed_landmarks) out->add_removed_landmarks(id);
  out->set_conflated_updates(update.conflated_updates);
  out->set_final(update.final);
  if (update.trajectory_revised_from) {
    out->set_trajectory_revised_from(*update.trajectory_revised_from);
  }
  if (update.consistency) {
    proto::ToProto(*update.consistency, out->mutable_consistency());
  }
}

}  // namespace rsp::server::api
