#include "proto/conversion.h"

#include <string>

#include "proto/team_config.h"

namespace rsp::proto {
namespace {

template <int N>
void ToProto(const Eigen::Matrix<double, N, N>& matrix,
             google::protobuf::RepeatedField<double>* out) {
  out->Clear();
  for (int r = 0; r < N; ++r) {
    for (int c = 0; c < N; ++c) out->Add(matrix(r, c));
  }
}

// Row-major N x N; anything but N * N values gives zero.
template <int N>
Eigen::Matrix<double, N, N> FromProto(const google::protobuf::RepeatedField<double>& values) {
  Eigen::Matrix<double, N, N> matrix = Eigen::Matrix<double, N, N>::Zero();
  if (values.size() != N * N) return matrix;
  for (int r = 0; r < N; ++r) {
    for (int c = 0; c < N; ++c) matrix(r, c) = values.Get(r * N + c);
  }
  return matrix;
}

pb::SensorMessage Stamped(uint64_t sequence, double time) {
  pb::SensorMessage message;
  message.set_sequence(sequence);
  message.set_time(time);
  return message;
}

}  // namespace

grpc::Status ToGrpcStatus(const core::Status& status) {
  switch (status.code()) {
    case core::StatusCode::kOk:
      return grpc::Status::OK;
    case core::StatusCode::kInvalidArgument:
      return {grpc::StatusCode::INVALID_ARGUMENT, status.message()};
    case core::StatusCode::kFailedPrecondition:
      return {grpc::StatusCode::FAILED_PRECONDITION, status.message()};
    case core::StatusCode::kNotFound:
      return {grpc::StatusCode::NOT_FOUND, status.message()};
    case core::StatusCode::kAlreadyExists:
      return {grpc::StatusCode::ALREADY_EXISTS, status.message()};
    case core::StatusCode::kResourceExhausted:
      return {grpc::StatusCode::RESOURCE_EXHAUSTED, status.message()};
    case core::StatusCode::kUnavailable:
      return {grpc::StatusCode::UNAVAILABLE, status.message()};
    case core::StatusCode::kDataLoss:
      return {grpc::StatusCode::DATA_LOSS, status.message()};
    case core::StatusCode::kOutOfRange:
      return {grpc::StatusCode::OUT_OF_RANGE, status.message()};
    case core::StatusCode::kPermissionDenied:
      return {grpc::StatusCode::PERMISSION_DENIED, status.message()};
  }
  return {grpc::StatusCode::INTERNAL, status.message()};
}

core::Pose2 FromProto(const pb::Pose2& pose) { return {pose.x(), pose.y(), pose.theta()}; }

void ToProto(const core::Pose2& pose, pb::Pose2* out) {
  out->set_x(pose.x);
  out->set_y(pose.y);
  out->set_theta(pose.theta);
}

core::Status FromProto(const pb::CreateSessionRequest& request, core::PoseEstimate* initial) {
  return FromProto(request.initial_pose(), request.initial_covariance(), "initial", initial);
}

pb::SensorMessage ToProto(uint64_t sequence, const core::OdometryPose& odometry) {
  pb::SensorMessage message = Stamped(sequence, odometry.time);
  ToProto(odometry.pose, message.mutable_odometry()->mutable_pose());
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::ControlInput& control) {
  pb::SensorMessage message = Stamped(sequence, control.time);
  message.mutable_control()->set_u0(control.u.x());
  message.mutable_control()->set_u1(control.u.y());
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::LaserScan& scan) {
  pb::SensorMessage message = Stamped(sequence, scan.time);
  auto* out = message.mutable_scan();
  out->set_angle_min(scan.angle_min);
  out->set_angle_increment(scan.angle_increment);
  out->mutable_ranges()->Reserve(static_cast<int>(scan.ranges.size()));
  for (const double range : scan.ranges) out->add_ranges(static_cast<float>(range));
  out->mutable_intensities()->Add(scan.intensities.begin(), scan.intensities.end());
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::ObservationSet& observations) {
  pb::SensorMessage message = Stamped(sequence, observations.time);
  auto* out = message.mutable_observations();
  for (const auto& z : observations.observations) {
    auto* observation = out->add_observations();
    observation->set_range(z.range);
    observation->set_bearing(z.bearing);
    observation->set_diameter(z.diameter);
    ToProto<2>(z.covariance, observation->mutable_covariance());
    if (z.known_id != core::kNoKnownId) observation->set_known_id(z.known_id);
  }
  return message;
}

core::LaserScan FromProto(const pb::LaserScan& scan, double time) {
  core::LaserScan out;
  out.time = time;
  out.angle_min = scan.angle_min();
  out.angle_increment = scan.angle_increment();
  out.ranges.assign(scan.ranges().begin(), scan.ranges().end());
  out.intensities.assign(scan.intensities().begin(), scan.intensities().end());
  return out;
}

core::Status FromProto(const pb::Observations& observations, double time,
                       const Eigen::Matrix2d& default_covariance, core::ObservationSet* out) {
  out->time = time;
  out->observations.clear();
  for (const auto& z : observations.observations()) {
    core::RangeBearing observation;
    observation.range = z.range();
    observation.bearing = z.bearing();
    observation.diameter = z.diameter();
    if (z.covariance_size() == 0) {
      observation.covariance = default_covariance;
    } else if (z.covariance_size() == 4) {
      observation.covariance = FromProto<2>(z.covariance());
    } else {
      return core::Status::InvalidArgument(
          "observations.covariance must have 4 values (row-major 2x2) or none, got " +
          std::to_string(z.covariance_size()));
    }
    if (z.has_known_id()) observation.known_id = z.known_id();
    out->observations.push_back(observation);
  }
  return core::Status::Ok();
}

void ToProto(const core::PoseEstimate& pose, pb::PoseEstimate* out) {
  ToProto(pose.pose, out->mutable_pose());
  ToProto<3>(pose.covariance, out->mutable_covariance());
}

void ToProto(const core::LandmarkEstimate& landmark, pb::Landmark* out) {
  out->set_id(landmark.id);
  out->set_x(landmark.position.x());
  out->set_y(landmark.position.y());
  ToProto<2>(landmark.covariance, out->mutable_covariance());
  out->set_status(landmark.status == core::LandmarkStatus::kConfirmed ? pb::LANDMARK_CONFIRMED
                                                                      : pb::LANDMARK_TENTATIVE);
  out->set_sightings(landmark.sightings);
  if (landmark.known_id != core::kNoKnownId) out->set_known_id(landmark.known_id);
}

core::PoseEstimate FromProto(const pb::PoseEstimate& pose) {
  return {FromProto(pose.pose()), FromProto<3>(pose.covariance())};
}

core::LandmarkEstimate FromProto(const pb::Landmark& landmark) {
  core::LandmarkEstimate out;
  out.id = landmark.id();
  out.position = {landmark.x(), landmark.y()};
  out.covariance = FromProto<2>(landmark.covariance());
  out.status = landmark.status() == pb::LANDMARK_TENTATIVE ? core::LandmarkStatus::kTentative
                                                           : core::LandmarkStatus::kConfirmed;
  out.sightings = landmark.sightings();
  out.known_id = landmark.has_known_id() ? landmark.known_id() : core::kNoKnownId;
  return out;
}

void ToProto(const core::RelocalizationStatus& status, pb::LocalizationStatus* out) {
  out->set_state(status.state == core::LocalizationState::kLocked ? pb::LOCALIZATION_LOCKED
                                                                  : pb::LOCALIZATION_SEARCHING);
  out->set_locks(static_cast<uint64_t>(status.locks));
  out->set_lost_locks(static_cast<uint64_t>(status.lost_locks));
  out->set_off_map_searches(static_cast<uint64_t>(status.off_map_searches));
  out->set_searched_scans(static_cast<uint64_t>(status.searched_scans));
  if (status.first_lock_time) out->set_first_lock_time(*status.first_lock_time);
  if (status.last_lock_time) out->set_last_lock_time(*status.last_lock_time);
  out->set_scans_until_first_lock(static_cast<uint64_t>(status.scans_until_first_lock));
  out->set_last_event(status.last_event);
}

void ToProto(const core::ConsistencyReport& report, pb::ConsistencyStatus* out) {
  switch (report.state) {
    case core::HealthState::kConsistent:
      out->set_state(pb::HEALTH_CONSISTENT);
      break;
    case core::HealthState::kDegraded:
      out->set_state(pb::HEALTH_DEGRADED);
      break;
    case core::HealthState::kDiverged:
      out->set_state(pb::HEALTH_DIVERGED);
      break;
  }
  out->set_reason(report.reason);
  out->set_nis_samples(static_cast<uint32_t>(report.nis_samples));
  out->set_nis_mean(report.nis_mean);
  out->set_nis_lower(report.nis_lower);
  out->set_nis_upper(report.nis_upper);
  out->set_judged_sightings(static_cast<uint32_t>(report.judged_sightings));
  out->set_rejected_share(report.rejected_share);
  out->set_range_innovation_mean(report.innovation_mean.x());
  out->set_bearing_innovation_mean(report.innovation_mean.y());
  out->set_state_changes(static_cast<uint64_t>(report.state_changes));
  out->set_recoveries(static_cast<uint64_t>(report.recoveries));
  out->set_rejected_sightings(static_cast<uint64_t>(report.rejected_sightings));
  out->set_suspected_doubles(static_cast<uint32_t>(report.suspected_doubles));
  out->set_unseen_share(report.unseen_share);
  out->set_crowded_pairs(static_cast<uint32_t>(report.crowded_pairs));
}

core::ConsistencyReport FromProto(const pb::ConsistencyStatus& status) {
  core::ConsistencyReport report;
  report.state = status.state() == pb::HEALTH_DIVERGED   ? core::HealthState::kDiverged
                 : status.state() == pb::HEALTH_DEGRADED ? core::HealthState::kDegraded
                                                         : core::HealthState::kConsistent;
  report.reason = status.reason();
  report.nis_samples = static_cast<int>(status.nis_samples());
  report.nis_mean = status.nis_mean();
  report.nis_lower = status.nis_lower();
  report.nis_upper = status.nis_upper();
  report.judged_sightings = static_cast<int>(status.judged_sightings());
  report.rejected_share = status.rejected_share();
  report.innovation_mean = {status.range_innovation_mean(), status.bearing_innovation_mean()};
  report.state_changes = static_cast<int64_t>(status.state_changes());
  report.recoveries = static_cast<int64_t>(status.recoveries());
  report.rejected_sightings = static_cast<int64_t>(status.rejected_sightings());
  report.suspected_doubles = static_cast<int>(status.suspected_doubles());
  report.unseen_share = status.unseen_share();
  report.crowded_pairs = static_cast<int>(status.crowded_pairs());
  return report;
}

core::CalibrationEstimate FromProto(const pb::CalibrationStatus& status) {
  core::CalibrationEstimate calibration;
  calibration.mean = {status.distance_scale(), status.turn_scale(), status.turn_bias(),
                      status.range_bias()};
  calibration.sigma << status.distance_scale_sigma(), status.turn_scale_sigma(),
      status.turn_bias_sigma(), status.range_bias_sigma();
  return calibration;
}

void ToProto(const core::CalibrationEstimate& calibration, pb::CalibrationStatus* out) {
  out->set_distance_scale(calibration.mean.distance_scale);
  out->set_turn_scale(calibration.mean.turn_scale);
  out->set_turn_bias(calibration.mean.turn_bias);
  out->set_range_bias(calibration.mean.range_bias);
  out->set_distance_scale_sigma(calibration.sigma(0));
  out->set_turn_scale_sigma(calibration.sigma(1));
  out->set_turn_bias_sigma(calibration.sigma(2));
  out->set_range_bias_sigma(calibration.sigma(3));
}

}  // namespace rsp::proto
