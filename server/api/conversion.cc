#include "server/api/conversion.h"

#include <cmath>
#include <limits>

namespace rsp::api {
namespace {

// Copies an optional proto field over a core default.
template <typename Message, typename Has, typename Get, typename T>
void Override(const Message& message, Has has, Get get, T* field) {
  if ((message.*has)()) *field = static_cast<T>((message.*get)());
}

core::Pose2 FromProto(const pb::Pose2& pose) { return {pose.x(), pose.y(), pose.theta()}; }

void ToProto(const core::Pose2& pose, pb::Pose2* out) {
  out->set_x(pose.x);
  out->set_y(pose.y);
  out->set_theta(pose.theta);
}

template <int N>
void ToProto(const Eigen::Matrix<double, N, N>& matrix,
             google::protobuf::RepeatedField<double>* out) {
  out->Clear();
  for (int r = 0; r < N; ++r) {
    for (int c = 0; c < N; ++c) out->Add(matrix(r, c));
  }
}

template <int N>
Eigen::Matrix<double, N, N> FromProto(const google::protobuf::RepeatedField<double>& values) {
  Eigen::Matrix<double, N, N> matrix = Eigen::Matrix<double, N, N>::Zero();
  if (values.size() != N * N) return matrix;
  for (int r = 0; r < N; ++r) {
    for (int c = 0; c < N; ++c) matrix(r, c) = values.Get(r * N + c);
  }
  return matrix;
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
  }
  return {grpc::StatusCode::INTERNAL, status.message()};
}

core::Status FromProto(const pb::SessionConfig& config, core::PipelineOptions* options) {
  core::PipelineOptions o;
  switch (config.algorithm()) {
    case pb::ALGORITHM_UNSPECIFIED:
    case pb::ALGORITHM_EKF:
      o.algorithm = core::Algorithm::kEkf;
      break;
    case pb::ALGORITHM_MPF:
      o.algorithm = core::Algorithm::kMpf;
      break;
    case pb::ALGORITHM_FASTSLAM2:
      o.algorithm = core::Algorithm::kFastSlam2;
      break;
    default:
      return core::Status::InvalidArgument("config.algorithm " +
                                           std::to_string(config.algorithm()) + " is unknown");
  }
  const auto& laser = config.laser();
  using L = pb::LaserConfig;
  Override(laser, &L::has_min_range_m, &L::min_range_m, &o.laser.min_range_m);
  Override(laser, &L::has_max_range_m, &L::max_range_m, &o.laser.max_range_m);
  Override(laser, &L::has_beam_count, &L::beam_count, &o.laser.beam_count);
  Override(laser, &L::has_field_of_view_rad, &L::field_of_view_rad, &o.laser.field_of_view_rad);
  Override(laser, &L::has_angular_resolution_rad, &L::angular_resolution_rad,
           &o.laser.angular_resolution_rad);
  Override(laser, &L::has_range_sigma_m, &L::range_sigma_m, &o.laser.range_sigma_m);
  if (laser.has_robot_t_sensor()) o.laser.robot_T_sensor = FromProto(laser.robot_t_sensor());

  const auto& extractor = config.extractor();
  using E = pb::ExtractorConfig;
  Override(extractor, &E::has_segment_jump_m, &E::segment_jump_m, &o.extractor.segment_jump_m);
  Override(extractor, &E::has_min_points, &E::min_points, &o.extractor.min_points);
  Override(extractor, &E::has_silhouette_min_points, &E::silhouette_min_points,
           &o.extractor.silhouette_min_points);
  Override(extractor, &E::has_bridge_gap_beams, &E::bridge_gap_beams,
           &o.extractor.bridge_gap_beams);
  Override(extractor, &E::has_bridge_jump_m, &E::bridge_jump_m, &o.extractor.bridge_jump_m);
  Override(extractor, &E::has_min_background_gap_m, &E::min_background_gap_m,
           &o.extractor.min_background_gap_m);
  Override(extractor, &E::has_min_diameter_m, &E::min_diameter_m, &o.extractor.min_diameter_m);
  Override(extractor, &E::has_max_diameter_m, &E::max_diameter_m, &o.extractor.max_diameter_m);
  Override(extractor, &E::has_max_fit_rms_sigmas, &E::max_fit_rms_sigmas,
           &o.extractor.max_fit_rms_sigmas);
  Override(extractor, &E::has_reject_occluded, &E::reject_occluded, &o.extractor.reject_occluded);
  Override(extractor, &E::has_range_sigma_floor_m, &E::range_sigma_floor_m,
           &o.extractor.range_sigma_floor_m);
  Override(extractor, &E::has_bearing_sigma_floor_rad, &E::bearing_sigma_floor_rad,
           &o.extractor.bearing_sigma_floor_rad);

  const auto& motion = config.motion();
  switch (motion.type()) {
    case pb::MOTION_MODEL_UNSPECIFIED:
    case pb::MOTION_MODEL_ODOMETRY:
      o.motion.type = core::MotionModelType::kOdometry;
      break;
    case pb::MOTION_MODEL_VELOCITY:
      o.motion.type = core::MotionModelType::kVelocity;
      break;
    case pb::MOTION_MODEL_ACKERMANN:
      o.motion.type = core::MotionModelType::kAckermann;
      break;
    default:
      return core::Status::InvalidArgument("config.motion.type " + std::to_string(motion.type()) +
                                           " is unknown");
  }
  using M = pb::MotionConfig;
  Override(motion, &M::has_wheelbase_m, &M::wheelbase_m, &o.motion.ackermann.wheelbase_m);
  Override(motion, &M::has_encoder_lateral_offset_m, &M::encoder_lateral_offset_m,
           &o.motion.ackermann.encoder_lateral_offset_m);
  const auto& noise = motion.noise();
  using N = pb::MotionNoiseConfig;
  Override(noise, &N::has_kappa, &N::kappa, &o.motion.noise.kappa);
  Override(noise, &N::has_distance_var_per_m, &N::distance_var_per_m,
           &o.motion.noise.distance_var_per_m);
  Override(noise, &N::has_dtheta_var_per_rad, &N::dtheta_var_per_rad,
           &o.motion.noise.dtheta_var_per_rad);
  Override(noise, &N::has_dtheta_var_per_m, &N::dtheta_var_per_m, &o.motion.noise.dtheta_var_per_m);
  Override(noise, &N::has_position_var_per_s, &N::position_var_per_s,
           &o.motion.noise.position_var_per_s);
  Override(noise, &N::has_heading_var_per_s, &N::heading_var_per_s,
           &o.motion.noise.heading_var_per_s);

  const auto& association = config.association();
  switch (association.mode()) {
    case pb::ASSOCIATION_UNSPECIFIED:
    case pb::ASSOCIATION_NEAREST_NEIGHBOUR:
      o.association.mode = core::AssociationMode::kNearestNeighbour;
      break;
    case pb::ASSOCIATION_KNOWN_ID:
      o.association.mode = core::AssociationMode::kKnownId;
      break;
    case pb::ASSOCIATION_JOINT_COMPATIBILITY:
      o.association.mode = core::AssociationMode::kJointCompatibility;
      break;
    default:
      return core::Status::InvalidArgument("config.association.mode " +
                                           std::to_string(association.mode()) + " is unknown");
  }
  using A = pb::AssociationConfig;
  Override(association, &A::has_gate_chi2, &A::gate_chi2, &o.association.gate_chi2);
  Override(association, &A::has_new_landmark_chi2, &A::new_landmark_chi2,
           &o.association.new_landmark_chi2);
  Override(association, &A::has_search_radius_m, &A::search_radius_m,
           &o.association.search_radius_m);
  Override(association, &A::has_joint_max_nodes, &A::joint_max_nodes,
           &o.association.joint_max_nodes);

  const auto& maintenance = config.maintenance();
  using T = pb::MaintenanceConfig;
  Override(maintenance, &T::has_promote_after_sightings, &T::promote_after_sightings,
           &o.maintenance.promote_after_sightings);
  Override(maintenance, &T::has_drop_tentative_after_misses, &T::drop_tentative_after_misses,
           &o.maintenance.drop_tentative_after_misses);
  Override(maintenance, &T::has_tentative_gate_m, &T::tentative_gate_m,
           &o.maintenance.tentative_gate_m);
  Override(maintenance, &T::has_drop_confirmed_after_misses, &T::drop_confirmed_after_misses,
           &o.maintenance.drop_confirmed_after_misses);
  Override(maintenance, &T::has_view_margin_m, &T::view_margin_m, &o.maintenance.view_margin_m);
  Override(maintenance, &T::has_view_margin_rad, &T::view_margin_rad,
           &o.maintenance.view_margin_rad);

  switch (config.scan_timing()) {
    case pb::SCAN_TIMING_UNSPECIFIED:
    case pb::SCAN_TIMING_EXTRAPOLATE:
      o.scan_timing = core::ScanTiming::kExtrapolate;
      break;
    case pb::SCAN_TIMING_INTERPOLATE:
      o.scan_timing = core::ScanTiming::kInterpolate;
      break;
    default:
      return core::Status::InvalidArgument("config.scan_timing " +
                                           std::to_string(config.scan_timing()) + " is unknown");
  }
  using C = pb::SessionConfig;
  Override(config, &C::has_max_extrapolation_s, &C::max_extrapolation_s, &o.max_extrapolation_s);
  Override(config, &C::has_max_observation_lag_s, &C::max_observation_lag_s,
           &o.max_observation_lag_s);
  Override(config, &C::has_max_pending_observation_sets, &C::max_pending_observation_sets,
           &o.max_pending_observation_sets);
  Override(config, &C::has_seed, &C::seed, &o.particles.seed);
  const auto& observation_noise = config.observation_noise();
  if (observation_noise.has_range_sigma_m()) {
    o.observation_noise.range_sigma_m = observation_noise.range_sigma_m();
  }
  if (observation_noise.has_bearing_sigma_rad()) {
    o.observation_noise.bearing_sigma_rad = observation_noise.bearing_sigma_rad();
  }
  const auto& particles = config.particles();
  using P = pb::ParticleConfig;
  Override(particles, &P::has_pose_particles, &P::pose_particles, &o.particles.pose_particles);
  Override(particles, &P::has_landmark_particles, &P::landmark_particles,
           &o.particles.landmark_particles);
  Override(particles, &P::has_resample_ess_fraction, &P::resample_ess_fraction,
           &o.particles.resample_ess_fraction);
  switch (particles.noise()) {
    case pb::NOISE_DISTRIBUTION_UNSPECIFIED:
    case pb::NOISE_DISTRIBUTION_GAUSSIAN:
      o.particles.noise.type = core::NoiseDistributionType::kGaussian;
      break;
    case pb::NOISE_DISTRIBUTION_STUDENT_T:
      o.particles.noise.type = core::NoiseDistributionType::kStudentT;
      break;
    default:
      return core::Status::InvalidArgument("config.particles.noise " +
                                           std::to_string(particles.noise()) + " is unknown");
  }
  Override(particles, &P::has_student_t_dof, &P::student_t_dof, &o.particles.noise.student_t_dof);
  RSP_RETURN_IF_ERROR(o.Validate());
  *options = o;
  return core::Status::Ok();
}

void ToProto(const core::PipelineOptions& o, pb::SessionConfig* config) {
  config->Clear();
  switch (o.algorithm) {
    case core::Algorithm::kEkf:
      config->set_algorithm(pb::ALGORITHM_EKF);
      break;
    case core::Algorithm::kMpf:
      config->set_algorithm(pb::ALGORITHM_MPF);
      break;
    case core::Algorithm::kFastSlam2:
      config->set_algorithm(pb::ALGORITHM_FASTSLAM2);
      break;
  }
  auto* laser = config->mutable_laser();
  laser->set_min_range_m(o.laser.min_range_m);
  laser->set_max_range_m(o.laser.max_range_m);
  laser->set_beam_count(o.laser.beam_count);
  laser->set_field_of_view_rad(o.laser.field_of_view_rad);
  laser->set_angular_resolution_rad(o.laser.angular_resolution_rad);
  laser->set_range_sigma_m(o.laser.range_sigma_m);
  ToProto(o.laser.robot_T_sensor, laser->mutable_robot_t_sensor());
  auto* extractor = config->mutable_extractor();
  extractor->set_segment_jump_m(o.extractor.segment_jump_m);
  extractor->set_min_points(o.extractor.min_points);
  extractor->set_silhouette_min_points(o.extractor.silhouette_min_points);
  extractor->set_bridge_gap_beams(o.extractor.bridge_gap_beams);
  extractor->set_min_background_gap_m(o.extractor.min_background_gap_m);
  extractor->set_bridge_jump_m(o.extractor.bridge_jump_m);
  extractor->set_min_diameter_m(o.extractor.min_diameter_m);
  extractor->set_max_diameter_m(o.extractor.max_diameter_m);
  extractor->set_max_fit_rms_sigmas(o.extractor.max_fit_rms_sigmas);
  extractor->set_reject_occluded(o.extractor.reject_occluded);
  extractor->set_range_sigma_floor_m(o.extractor.range_sigma_floor_m);
  extractor->set_bearing_sigma_floor_rad(o.extractor.bearing_sigma_floor_rad);
  auto* motion = config->mutable_motion();
  switch (o.motion.type) {
    case core::MotionModelType::kOdometry:
      motion->set_type(pb::MOTION_MODEL_ODOMETRY);
      break;
    case core::MotionModelType::kVelocity:
      motion->set_type(pb::MOTION_MODEL_VELOCITY);
      break;
    case core::MotionModelType::kAckermann:
      motion->set_type(pb::MOTION_MODEL_ACKERMANN);
      break;
  }
  motion->set_wheelbase_m(o.motion.ackermann.wheelbase_m);
  motion->set_encoder_lateral_offset_m(o.motion.ackermann.encoder_lateral_offset_m);
  auto* noise = motion->mutable_noise();
  noise->set_kappa(o.motion.noise.kappa);
  noise->set_distance_var_per_m(o.motion.noise.distance_var_per_m);
  noise->set_dtheta_var_per_rad(o.motion.noise.dtheta_var_per_rad);
  noise->set_dtheta_var_per_m(o.motion.noise.dtheta_var_per_m);
  noise->set_position_var_per_s(o.motion.noise.position_var_per_s);
  noise->set_heading_var_per_s(o.motion.noise.heading_var_per_s);
  auto* association = config->mutable_association();
  switch (o.association.mode) {
    case core::AssociationMode::kNearestNeighbour:
      association->set_mode(pb::ASSOCIATION_NEAREST_NEIGHBOUR);
      break;
    case core::AssociationMode::kKnownId:
      association->set_mode(pb::ASSOCIATION_KNOWN_ID);
      break;
    case core::AssociationMode::kJointCompatibility:
      association->set_mode(pb::ASSOCIATION_JOINT_COMPATIBILITY);
      break;
  }
  association->set_joint_max_nodes(o.association.joint_max_nodes);
  association->set_gate_chi2(o.association.gate_chi2);
  association->set_new_landmark_chi2(o.association.new_landmark_chi2);
  association->set_search_radius_m(o.association.search_radius_m);
  auto* maintenance = config->mutable_maintenance();
  maintenance->set_promote_after_sightings(o.maintenance.promote_after_sightings);
  maintenance->set_drop_tentative_after_misses(o.maintenance.drop_tentative_after_misses);
  maintenance->set_tentative_gate_m(o.maintenance.tentative_gate_m);
  maintenance->set_drop_confirmed_after_misses(o.maintenance.drop_confirmed_after_misses);
  maintenance->set_view_margin_m(o.maintenance.view_margin_m);
  maintenance->set_view_margin_rad(o.maintenance.view_margin_rad);
  config->set_max_observation_lag_s(o.max_observation_lag_s);
  config->set_max_pending_observation_sets(o.max_pending_observation_sets);
  config->set_scan_timing(o.scan_timing == core::ScanTiming::kInterpolate
                              ? pb::SCAN_TIMING_INTERPOLATE
                              : pb::SCAN_TIMING_EXTRAPOLATE);
  config->set_max_extrapolation_s(o.max_extrapolation_s);
  config->set_seed(o.particles.seed);
  auto* observation_noise = config->mutable_observation_noise();
  if (o.observation_noise.range_sigma_m) {
    observation_noise->set_range_sigma_m(*o.observation_noise.range_sigma_m);
  }
  observation_noise->set_bearing_sigma_rad(o.observation_noise.bearing_sigma_rad);
  auto* particles = config->mutable_particles();
  particles->set_pose_particles(o.particles.pose_particles);
  particles->set_landmark_particles(o.particles.landmark_particles);
  particles->set_resample_ess_fraction(o.particles.resample_ess_fraction);
  particles->set_noise(o.particles.noise.type == core::NoiseDistributionType::kStudentT
                           ? pb::NOISE_DISTRIBUTION_STUDENT_T
                           : pb::NOISE_DISTRIBUTION_GAUSSIAN);
  particles->set_student_t_dof(o.particles.noise.student_t_dof);
}

core::Status FromProto(const pb::CreateSessionRequest& request, core::PoseEstimate* initial) {
  initial->pose = FromProto(request.initial_pose());
  if (!initial->pose.IsFinite()) {
    return core::Status::InvalidArgument("initial_pose must be finite");
  }
  initial->pose.theta = core::WrapAngle(initial->pose.theta);
  if (request.initial_covariance_size() == 0) {
    initial->covariance = Eigen::Matrix3d::Identity() * 1e-8;
    return core::Status::Ok();
  }
  if (request.initial_covariance_size() != 9) {
    return core::Status::InvalidArgument(
        "initial_covariance must have 9 values (row-major 3x3), got " +
        std::to_string(request.initial_covariance_size()));
  }
  initial->covariance = FromProto<3>(request.initial_covariance());
  if (!initial->covariance.allFinite() ||
      !initial->covariance.isApprox(initial->covariance.transpose()) ||
      initial->covariance.diagonal().minCoeff() < 0.0) {
    return core::Status::InvalidArgument(
        "initial_covariance must be finite and symmetric with a "
        "non-negative diagonal");
  }
  return core::Status::Ok();
}

core::Status FromProto(const pb::SensorMessage& message, const std::string& stream_id,
                       const core::PipelineOptions& options, server::SensorInput* input) {
  input->stream_id = stream_id;
  input->sequence = message.sequence();
  const double time = message.time();
  switch (message.payload_case()) {
    case pb::SensorMessage::kOdometry:
      input->payload = core::OdometryPose{time, FromProto(message.odometry().pose())};
      return core::Status::Ok();
    case pb::SensorMessage::kControl:
      input->payload = core::ControlInput{time, {message.control().u0(), message.control().u1()}};
      return core::Status::Ok();
    case pb::SensorMessage::kScan: {
      core::LaserScan scan;
      scan.time = time;
      scan.angle_min = message.scan().angle_min();
      scan.angle_increment = message.scan().angle_increment();
      scan.ranges.assign(message.scan().ranges().begin(), message.scan().ranges().end());
      input->payload = std::move(scan);
      return core::Status::Ok();
    }
    case pb::SensorMessage::kObservations: {
      core::ObservationSet set;
      set.time = time;
      const Eigen::Matrix2d default_covariance =
          options.observation_noise.Covariance(options.laser);
      for (const auto& z : message.observations().observations()) {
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
        set.observations.push_back(observation);
      }
      input->payload = std::move(set);
      return core::Status::Ok();
    }
    case pb::SensorMessage::kOpen:
      return core::Status::InvalidArgument("a stream is opened once, by its first message");
    case pb::SensorMessage::PAYLOAD_NOT_SET:
      break;
  }
  return core::Status::InvalidArgument("sensor message " + std::to_string(message.sequence()) +
                                       " has no payload");
}

pb::SensorMessage ToProto(uint64_t sequence, const core::OdometryPose& odometry) {
  pb::SensorMessage message;
  message.set_sequence(sequence);
  message.set_time(odometry.time);
  ToProto(odometry.pose, message.mutable_odometry()->mutable_pose());
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::ControlInput& control) {
  pb::SensorMessage message;
  message.set_sequence(sequence);
  message.set_time(control.time);
  message.mutable_control()->set_u0(control.u.x());
  message.mutable_control()->set_u1(control.u.y());
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::LaserScan& scan) {
  pb::SensorMessage message;
  message.set_sequence(sequence);
  message.set_time(scan.time);
  auto* out = message.mutable_scan();
  out->set_angle_min(scan.angle_min);
  out->set_angle_increment(scan.angle_increment);
  out->mutable_ranges()->Reserve(static_cast<int>(scan.ranges.size()));
  for (const double range : scan.ranges) out->add_ranges(static_cast<float>(range));
  return message;
}

pb::SensorMessage ToProto(uint64_t sequence, const core::ObservationSet& observations) {
  pb::SensorMessage message;
  message.set_sequence(sequence);
  message.set_time(observations.time);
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

void ToProto(const server::SessionUpdate& update, pb::Update* out) {
  out->Clear();
  out->set_robot_time(update.robot_time);
  out->set_applied_messages(update.applied_messages);
  out->set_snapshot(update.snapshot);
  ToProto(update.pose, out->mutable_pose());
  for (const auto& landmark : update.landmarks) ToProto(landmark, out->add_landmarks());
  for (const int64_t id : update.removed_landmarks) out->add_removed_landmarks(id);
  out->set_conflated_updates(update.conflated_updates);
  out->set_final(update.final);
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

}  // namespace rsp::api
