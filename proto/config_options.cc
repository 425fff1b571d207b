#include "proto/config_options.h"

#include <google/protobuf/descriptor.h>

#include <functional>
#include <optional>
#include <sstream>
#include <type_traits>
#include <utility>

#include "proto/option_binding.h"

namespace rsp::proto {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using internal::Apply;
using internal::Binding;
using internal::Enum;
using internal::Pose;
using internal::Scalar;
using internal::Write;

using core::PipelineOptions;
using P = PipelineOptions;

// The options of SessionConfig outside the extractors, one line each.
const std::vector<Binding<P>>& SessionBindings() {
  static const auto* const bindings = new std::vector<Binding<P>>{
      Enum<P>(
          "algorithm", [](auto& o) -> auto& { return o.algorithm; },
          std::vector<std::pair<int, core::Algorithm>>{
              {pb::ALGORITHM_EKF, core::Algorithm::kEkf},
              {pb::ALGORITHM_MPF, core::Algorithm::kMpf},
              {pb::ALGORITHM_FASTSLAM2, core::Algorithm::kFastSlam2},
              {pb::ALGORITHM_SMOOTHER, core::Algorithm::kSmoother}}),
      Scalar<P>(
          "laser.min_range_m", [](auto& o) -> auto& { return o.laser.min_range_m; }),
      Scalar<P>(
          "laser.max_range_m", [](auto& o) -> auto& { return o.laser.max_range_m; }),
      Scalar<P>(
          "laser.beam_count", [](auto& o) -> auto& { return o.laser.beam_count; }),
      Scalar<P>(
          "laser.field_of_view_rad", [](auto& o) -> auto& { return o.laser.field_of_view_rad; }),
      Scalar<P>(
          "laser.angular_resolution_rad",
          [](auto& o) -> auto& { return o.laser.angular_resolution_rad; }),
      Scalar<P>(
          "laser.range_sigma_m", [](auto& o) -> auto& { return o.laser.range_sigma_m; }),
      Pose<P>(
          "laser.robot_t_sensor", [](auto& o) -> auto& { return o.laser.robot_T_sensor; }),
      Enum<P>(
          "motion.type", [](auto& o) -> auto& { return o.motion.type; },
          std::vector<std::pair<int, core::MotionModelType>>{
              {pb::MOTION_MODEL_ODOMETRY, core::MotionModelType::kOdometry},
              {pb::MOTION_MODEL_VELOCITY, core::MotionModelType::kVelocity},
              {pb::MOTION_MODEL_ACKERMANN, core::MotionModelType::kAckermann}}),
      Scalar<P>(
          "motion.wheelbase_m", [](auto& o) -> auto& { return o.motion.ackermann.wheelbase_m; }),
      Scalar<P>(
          "motion.encoder_lateral_offset_m",
          [](auto& o) -> auto& { return o.motion.ackermann.encoder_lateral_offset_m; }),
      Scalar<P>(
          "motion.noise.kappa", [](auto& o) -> auto& { return o.motion.noise.kappa; }),
      Scalar<P>(
          "motion.noise.distance_var_per_m",
          [](auto& o) -> auto& { return o.motion.noise.distance_var_per_m; }),
      Scalar<P>(
          "motion.noise.dtheta_var_per_rad",
          [](auto& o) -> auto& { return o.motion.noise.dtheta_var_per_rad; }),
      Scalar<P>(
          "motion.noise.dtheta_var_per_m",
          [](auto& o) -> auto& { return o.motion.noise.dtheta_var_per_m; }),
      Scalar<P>(
          "motion.noise.position_var_per_s",
          [](auto& o) -> auto& { return o.motion.noise.position_var_per_s; }),
      Scalar<P>(
          "motion.noise.heading_var_per_s",
          [](auto& o) -> auto& { return o.motion.noise.heading_var_per_s; }),
      Enum<P>(
          "association.mode", [](auto& o) -> auto& { return o.association.mode; },
          std::vector<std::pair<int, core::AssociationMode>>{
              {pb::ASSOCIATION_NEAREST_NEIGHBOUR, core::AssociationMode::kNearestNeighbour},
              {pb::ASSOCIATION_KNOWN_ID, core::AssociationMode::kKnownId},
              {pb::ASSOCIATION_JOINT_COMPATIBILITY, core::AssociationMode::kJointCompatibility}}),
      Scalar<P>(
          "association.gate_chi2", [](auto& o) -> auto& { return o.association.gate_chi2; }),
      Scalar<P>(
          "association.new_landmark_chi2",
          [](auto& o) -> auto& { return o.association.new_landmark_chi2; }),
      Scalar<P>(
          "association.search_radius_m",
          [](auto& o) -> auto& { return o.association.search_radius_m; }),
      Scalar<P>(
          "association.joint_max_nodes",
          [](auto& o) -> auto& { return o.association.joint_max_nodes; }),
      Scalar<P>(
          "maintenance.promote_after_sightings",
          [](auto& o) -> auto& { return o.maintenance.promote_after_sightings; }),
      Scalar<P>(
          "maintenance.drop_tentative_after_misses",
          [](auto& o) -> auto& { return o.maintenance.drop_tentative_after_misses; }),
      Scalar<P>(
          "maintenance.tentative_gate_m",
          [](auto& o) -> auto& { return o.maintenance.tentative_gate_m; }),
      Scalar<P>(
          "maintenance.drop_confirmed_after_misses",
          [](auto& o) -> auto& { return o.maintenance.drop_confirmed_after_misses; }),
      Scalar<P>(
          "maintenance.view_margin_m",
          [](auto& o) -> auto& { return o.maintenance.view_margin_m; }),
      Scalar<P>(
          "maintenance.view_margin_rad",
          [](auto& o) -> auto& { return o.maintenance.view_margin_rad; }),
      Scalar<P>(
          "maintenance.double_within_m",
          [](auto& o) -> auto& { return o.maintenance.doubles.within_m; }),
      Scalar<P>(
          "maintenance.double_exclusive_sightings",
          [](auto& o) -> auto& { return o.maintenance.doubles.exclusive_sightings; }),
      Scalar<P>(
          "maintenance.unseen_window_scans",
          [](auto& o) -> auto& { return o.maintenance.doubles.window_scans; }),
      Scalar<P>(
          "maintenance.double_replaced_sightings",
          [](auto& o) -> auto& { return o.maintenance.doubles.replaced_sightings; }),
      Scalar<P>(
          "maintenance.min_separation_m",
          [](auto& o) -> auto& { return o.maintenance.doubles.min_separation_m; }),
      Scalar<P>(
          "maintenance.merge_doubles",
          [](auto& o) -> auto& { return o.maintenance.merge_doubles; }),
      Scalar<P>(
          "maintenance.max_landmarks",
          [](auto& o) -> auto& { return o.maintenance.max_landmarks; }),
      Scalar<P>(
          "calibration.odometry", [](auto& o) -> auto& { return o.calibration.odometry; }),
      Scalar<P>(
          "calibration.distance_scale_sigma",
          [](auto& o) -> auto& { return o.calibration.distance_scale_sigma; }),
      Scalar<P>(
          "calibration.turn_scale_sigma",
          [](auto& o) -> auto& { return o.calibration.turn_scale_sigma; }),
      Scalar<P>(
          "calibration.turn_bias_sigma",
          [](auto& o) -> auto& { return o.calibration.turn_bias_sigma; }),
      Scalar<P>(
          "calibration.scale_var_per_s",
          [](auto& o) -> auto& { return o.calibration.scale_var_per_s; }),
      Scalar<P>(
          "calibration.turn_bias_var_per_s",
          [](auto& o) -> auto& { return o.calibration.turn_bias_var_per_s; }),
      Scalar<P>(
          "calibration.range_bias", [](auto& o) -> auto& { return o.calibration.range_bias; }),
      Scalar<P>(
          "calibration.range_bias_sigma",
          [](auto& o) -> auto& { return o.calibration.range_bias_sigma; }),
      Scalar<P>(
          "calibration.range_bias_var_per_s",
          [](auto& o) -> auto& { return o.calibration.range_bias_var_per_s; }),
      Scalar<P>(
          "consistency.window", [](auto& o) -> auto& { return o.consistency.window; }),
      Scalar<P>(
          "consistency.min_samples", [](auto& o) -> auto& { return o.consistency.min_samples; }),
      Scalar<P>(
          "consistency.confidence", [](auto& o) -> auto& { return o.consistency.confidence; }),
      Scalar<P>(
          "consistency.degraded_rejected_share",
          [](auto& o) -> auto& { return o.consistency.degraded_rejected_share; }),
      Scalar<P>(
          "consistency.diverged_rejected_share",
          [](auto& o) -> auto& { return o.consistency.diverged_rejected_share; }),
      Scalar<P>(
          "consistency.diverged_nis_ratio",
          [](auto& o) -> auto& { return o.consistency.diverged_nis_ratio; }),
      Scalar<P>(
          "consistency.bias_sigmas", [](auto& o) -> auto& { return o.consistency.bias_sigmas; }),
      Scalar<P>(
          "consistency.recover_after_rejections",
          [](auto& o) -> auto& { return o.consistency.recover_after_rejections; }),
      Scalar<P>(
          "consistency.recover_after_ambiguous",
          [](auto& o) -> auto& { return o.consistency.recover_after_ambiguous; }),
      Scalar<P>(
          "consistency.ambiguous_agreement",
          [](auto& o) -> auto& { return o.consistency.ambiguous_agreement; }),
      Scalar<P>(
          "consistency.settle_scans", [](auto& o) -> auto& { return o.consistency.settle_scans; }),
      Scalar<P>(
          "consistency.degraded_correction_m",
          [](auto& o) -> auto& { return o.consistency.degraded_correction_m; }),
      Scalar<P>(
          "consistency.correction_memory_scans",
          [](auto& o) -> auto& { return o.consistency.correction_memory_scans; }),
      Scalar<P>(
          "max_observation_lag_s", [](auto& o) -> auto& { return o.max_observation_lag_s; }),
      Scalar<P>(
          "max_pending_observation_sets",
          [](auto& o) -> auto& { return o.max_pending_observation_sets; }),
      Scalar<P>(
          "seed", [](auto& o) -> auto& { return o.particles.seed; }),
      Enum<P>(
          "scan_timing", [](auto& o) -> auto& { return o.scan_timing; },
          std::vector<std::pair<int, core::ScanTiming>>{
              {pb::SCAN_TIMING_EXTRAPOLATE, core::ScanTiming::kExtrapolate},
              {pb::SCAN_TIMING_INTERPOLATE, core::ScanTiming::kInterpolate}}),
      Scalar<P>(
          "max_extrapolation_s", [](auto& o) -> auto& { return o.max_extrapolation_s; }),
      Scalar<P>(
          "max_time_jump_s", [](auto& o) -> auto& { return o.max_time_jump_s; }),
      Scalar<P>(
          "time_jump_confirmations", [](auto& o) -> auto& { return o.time_jump_confirmations; }),
      Scalar<P>(
          "fuse_detections_within_m", [](auto& o) -> auto& { return o.fuse_detections_within_m; }),
      Scalar<P>(
          "particles.pose_particles", [](auto& o) -> auto& { return o.particles.pose_particles; }),
      Scalar<P>(
          "particles.landmark_particles",
          [](auto& o) -> auto& { return o.particles.landmark_particles; }),
      Scalar<P>(
          "particles.resample_ess_fraction",
          [](auto& o) -> auto& { return o.particles.resample_ess_fraction; }),
      Scalar<P>(
          "particles.independent_sighting_m",
          [](auto& o) -> auto& { return o.particles.independent_sighting_m; }),
      Scalar<P>(
          "particles.max_scan_ms", [](auto& o) -> auto& { return o.particles.max_scan_ms; }),
      Scalar<P>(
          "particles.min_pose_particles",
          [](auto& o) -> auto& { return o.particles.min_pose_particles; }),
      Scalar<P>(
          "particles.calibrate_odometry",
          [](auto& o) -> auto& { return o.particles.calibrate_odometry; }),
      Enum<P>(
          "particles.noise", [](auto& o) -> auto& { return o.particles.noise.type; },
          std::vector<std::pair<int, core::NoiseDistributionType>>{
              {pb::NOISE_DISTRIBUTION_GAUSSIAN, core::NoiseDistributionType::kGaussian},
              {pb::NOISE_DISTRIBUTION_STUDENT_T, core::NoiseDistributionType::kStudentT}}),
      Scalar<P>(
          "particles.student_t_dof",
          [](auto& o) -> auto& { return o.particles.noise.student_t_dof; }),
      Scalar<P>(
          "ekf.observability_constraint_heading_sigma_rad",
          [](auto& o) -> auto& { return o.ekf.observability_constraint_heading_sigma_rad; }),
      Scalar<P>(
          "ekf.compressed.enabled", [](auto& o) -> auto& { return o.ekf.compressed.enabled; }),
      Scalar<P>(
          "ekf.compressed.area_radius_m",
          [](auto& o) -> auto& { return o.ekf.compressed.area_radius_m; }),
      Scalar<P>(
          "ekf.compressed.view_margin_m",
          [](auto& o) -> auto& { return o.ekf.compressed.view_margin_m; }),
      Scalar<P>(
          "smoother.window_poses", [](auto& o) -> auto& { return o.smoother.window_poses; }),
      Scalar<P>(
          "smoother.window_iterations",
          [](auto& o) -> auto& { return o.smoother.window_iterations; }),
      Scalar<P>(
          "smoother.window_fixed_sightings",
          [](auto& o) -> auto& { return o.smoother.window_fixed_sightings; }),
      Scalar<P>(
          "smoother.full_iterations", [](auto& o) -> auto& { return o.smoother.full_iterations; }),
      Scalar<P>(
          "smoother.loop_closure_gap_poses",
          [](auto& o) -> auto& { return o.smoother.loop_closure_gap_poses; }),
      Scalar<P>(
          "smoother.full_every_poses",
          [](auto& o) -> auto& { return o.smoother.full_every_poses; }),
      Scalar<P>(
          "smoother.merge_after_poses",
          [](auto& o) -> auto& { return o.smoother.merge_after_poses; }),
      Enum<P>(
          "smoother.loss", [](auto& o) -> auto& { return o.smoother.loss; },
          std::vector<std::pair<int, core::RobustLoss>>{
              {pb::ROBUST_LOSS_NONE, core::RobustLoss::kNone},
              {pb::ROBUST_LOSS_HUBER, core::RobustLoss::kHuber},
              {pb::ROBUST_LOSS_CAUCHY, core::RobustLoss::kCauchy}}),
      Scalar<P>(
          "smoother.loss_scale", [](auto& o) -> auto& { return o.smoother.loss_scale; }),
      Scalar<P>(
          "smoother.drift_scale", [](auto& o) -> auto& { return o.smoother.drift_scale; }),
      Scalar<P>(
          "smoother.keyframe_interval_s",
          [](auto& o) -> auto& { return o.smoother.keyframe_interval_s; }),
      Scalar<P>(
          "smoother.merge_max_added_chi2",
          [](auto& o) -> auto& { return o.smoother.merge_max_added_chi2; }),
      Scalar<P>(
          "smoother.merge_test_sightings",
          [](auto& o) -> auto& { return o.smoother.merge_test_sightings; }),
      Scalar<P>(
          "observation_noise.range_sigma_m",
          [](auto& o) -> auto& { return o.observation_noise.range_sigma_m; }),
      Scalar<P>(
          "observation_noise.bearing_sigma_rad",
          [](auto& o) -> auto& { return o.observation_noise.bearing_sigma_rad; }),
      Scalar<P>(
          "relocalization.window_scans",
          [](auto& o) -> auto& { return o.relocalization.window_scans; }),
      Scalar<P>(
          "relocalization.pair_tolerance_m",
          [](auto& o) -> auto& { return o.relocalization.pair_tolerance_m; }),
      Scalar<P>(
          "relocalization.inlier_gate_m",
          [](auto& o) -> auto& { return o.relocalization.inlier_gate_m; }),
      Scalar<P>(
          "relocalization.min_inliers",
          [](auto& o) -> auto& { return o.relocalization.min_inliers; }),
      Scalar<P>(
          "relocalization.min_inlier_share",
          [](auto& o) -> auto& { return o.relocalization.min_inlier_share; }),
      Scalar<P>(
          "relocalization.ambiguity_margin",
          [](auto& o) -> auto& { return o.relocalization.ambiguity_margin; }),
      Scalar<P>(
          "relocalization.hypotheses_per_scan",
          [](auto& o) -> auto& { return o.relocalization.hypotheses_per_scan; }),
      Scalar<P>(
          "relocalization.check_window_scans",
          [](auto& o) -> auto& { return o.relocalization.check_window_scans; }),
      Scalar<P>(
          "relocalization.min_check_observations",
          [](auto& o) -> auto& { return o.relocalization.min_check_observations; }),
      Scalar<P>(
          "relocalization.min_match_share",
          [](auto& o) -> auto& { return o.relocalization.min_match_share; }),
      Scalar<P>(
          "relocalization.max_pair_distance_m",
          [](auto& o) -> auto& { return o.relocalization.max_pair_distance_m; }),
      Scalar<P>(
          "relocalization.max_pairs", [](auto& o) -> auto& { return o.relocalization.max_pairs; }),
      Scalar<P>(
          "revisits.enabled", [](auto& o) -> auto& { return o.revisits.enabled; }),
      Scalar<P>(
          "revisits.window_scans", [](auto& o) -> auto& { return o.revisits.window_scans; }),
      Scalar<P>(
          "revisits.recent_s", [](auto& o) -> auto& { return o.revisits.recent_s; }),
      Scalar<P>(
          "revisits.min_unexplained", [](auto& o) -> auto& { return o.revisits.min_unexplained; }),
      Scalar<P>(
          "revisits.pair_tolerance_m",
          [](auto& o) -> auto& { return o.revisits.pair_tolerance_m; }),
      Scalar<P>(
          "revisits.inlier_gate_m", [](auto& o) -> auto& { return o.revisits.inlier_gate_m; }),
      Scalar<P>(
          "revisits.draws", [](auto& o) -> auto& { return o.revisits.draws; }),
      Scalar<P>(
          "revisits.min_support", [](auto& o) -> auto& { return o.revisits.min_support; }),
      Scalar<P>(
          "revisits.min_gain", [](auto& o) -> auto& { return o.revisits.min_gain; }),
      Scalar<P>(
          "revisits.ambiguity_margin",
          [](auto& o) -> auto& { return o.revisits.ambiguity_margin; }),
      Scalar<P>(
          "revisits.max_false_match_probability",
          [](auto& o) -> auto& { return o.revisits.max_false_match_probability; }),
      Scalar<P>(
          "revisits.search_radius_m", [](auto& o) -> auto& { return o.revisits.search_radius_m; }),
      Scalar<P>(
          "revisits.max_candidates", [](auto& o) -> auto& { return o.revisits.max_candidates; }),
      Scalar<P>(
          "revisits.min_support_share",
          [](auto& o) -> auto& { return o.revisits.min_support_share; }),
      Scalar<P>(
          "revisits.max_correction_m",
          [](auto& o) -> auto& { return o.revisits.max_correction_m; }),
      Scalar<P>(
          "revisits.max_correction_rad",
          [](auto& o) -> auto& { return o.revisits.max_correction_rad; }),
  };
  return *bindings;
}

using C = core::CylinderExtractorOptions;

// CylinderExtractorConfig.
const std::vector<Binding<C>>& CylinderBindings() {
  static const auto* const bindings = new std::vector<Binding<C>>{
      Scalar<C>(
          "segment_jump_m", [](auto& o) -> auto& { return o.segment_jump_m; }),
      Scalar<C>(
          "bridge_gap_beams", [](auto& o) -> auto& { return o.bridge_gap_beams; }),
      Scalar<C>(
          "bridge_jump_m", [](auto& o) -> auto& { return o.bridge_jump_m; }),
      Scalar<C>(
          "min_points", [](auto& o) -> auto& { return o.min_points; }),
      Scalar<C>(
          "min_diameter_m", [](auto& o) -> auto& { return o.min_diameter_m; }),
      Scalar<C>(
          "max_diameter_m", [](auto& o) -> auto& { return o.max_diameter_m; }),
      Scalar<C>(
          "max_fit_rms_sigmas", [](auto& o) -> auto& { return o.max_fit_rms_sigmas; }),
      Scalar<C>(
          "reject_occluded", [](auto& o) -> auto& { return o.reject_occluded; }),
      Scalar<C>(
          "min_background_gap_m", [](auto& o) -> auto& { return o.min_background_gap_m; }),
      Scalar<C>(
          "max_fit_iterations", [](auto& o) -> auto& { return o.max_fit_iterations; }),
      Scalar<C>(
          "range_sigma_floor_m", [](auto& o) -> auto& { return o.range_sigma_floor_m; }),
      Scalar<C>(
          "bearing_sigma_floor_rad", [](auto& o) -> auto& { return o.bearing_sigma_floor_rad; }),
      Scalar<C>(
          "silhouette_min_points", [](auto& o) -> auto& { return o.silhouette_min_points; }),
  };
  return *bindings;
}

using R = core::ReflectorExtractorOptions;

// ReflectorExtractorConfig.
const std::vector<Binding<R>>& ReflectorBindings() {
  static const auto* const bindings = new std::vector<Binding<R>>{
      Scalar<R>(
          "min_intensity", [](auto& o) -> auto& { return o.min_intensity; }),
      Scalar<R>(
          "min_points", [](auto& o) -> auto& { return o.min_points; }),
      Scalar<R>(
          "cluster_jump_m", [](auto& o) -> auto& { return o.cluster_jump_m; }),
      Scalar<R>(
          "max_width_m", [](auto& o) -> auto& { return o.max_width_m; }),
      Scalar<R>(
          "reflector_radius_m", [](auto& o) -> auto& { return o.reflector_radius_m; }),
      Scalar<R>(
          "reject_cut", [](auto& o) -> auto& { return o.reject_cut; }),
      Scalar<R>(
          "range_sigma_floor_m", [](auto& o) -> auto& { return o.range_sigma_floor_m; }),
      Scalar<R>(
          "bearing_sigma_floor_rad", [](auto& o) -> auto& { return o.bearing_sigma_floor_rad; }),
  };
  return *bindings;
}

core::Status ApplyExtractor(const pb::ExtractorConfig& config, int index,
                            core::ExtractorOptions* out) {
  switch (config.kind_case()) {
    case pb::ExtractorConfig::kCylinders: {
      core::CylinderExtractorOptions options;
      RSP_RETURN_IF_ERROR(Apply(config.cylinders(), CylinderBindings(), &options));
      *out = options;
      return core::Status::Ok();
    }
    case pb::ExtractorConfig::kReflectors: {
      core::ReflectorExtractorOptions options;
      RSP_RETURN_IF_ERROR(Apply(config.reflectors(), ReflectorBindings(), &options));
      *out = options;
      return core::Status::Ok();
    }
    case pb::ExtractorConfig::KIND_NOT_SET:
      break;
  }
  return core::Status::InvalidArgument("config.extractors[" + std::to_string(index) +
                                       "] names no extractor (cylinders or reflectors)");
}

template <typename Options>
void AppendPaths(const std::string& prefix, const std::vector<Binding<Options>>& bindings,
                 std::vector<std::string>* paths) {
  for (const auto& binding : bindings) paths->push_back(prefix + binding.path);
}

}  // namespace

core::Status ApplyConfig(const pb::SessionConfig& config, core::PipelineOptions* options) {
  RSP_RETURN_IF_ERROR(Apply(config, SessionBindings(), options));
  if (config.extractors_size() > 0) {
    std::vector<core::ExtractorOptions> extractors(config.extractors_size());
    for (int k = 0; k < config.extractors_size(); ++k) {
      RSP_RETURN_IF_ERROR(ApplyExtractor(config.extractors(k), k, &extractors[k]));
    }
    options->extractors = std::move(extractors);
  }
  return core::Status::Ok();
}

core::Status FromProto(const pb::SessionConfig& config, core::ValidPipelineOptions* options) {
  core::PipelineOptions result;
  RSP_RETURN_IF_ERROR(ApplyConfig(config, &result));
  return core::ValidPipelineOptions::Make(std::move(result), options);
}

core::Status FromProto(const pb::SessionConfig& config, core::PipelineOptions* options) {
  core::ValidPipelineOptions valid;
  RSP_RETURN_IF_ERROR(FromProto(config, &valid));
  *options = *valid;
  return core::Status::Ok();
}

void ToProto(const core::PipelineOptions& options, pb::SessionConfig* config) {
  config->Clear();
  Write(options, SessionBindings(), config);
  for (const auto& extractor : options.extractors) {
    auto* out = config->add_extractors();
    if (const auto* cylinders = std::get_if<core::CylinderExtractorOptions>(&extractor)) {
      Write(*cylinders, CylinderBindings(), out->mutable_cylinders());
    } else {
      Write(std::get<core::ReflectorExtractorOptions>(extractor), ReflectorBindings(),
            out->mutable_reflectors());
    }
  }
}

std::vector<std::string> BoundConfigPaths() {
  std::vector<std::string> paths;
  AppendPaths("", SessionBindings(), &paths);
  AppendPaths("extractors.cylinders.", CylinderBindings(), &paths);
  AppendPaths("extractors.reflectors.", ReflectorBindings(), &paths);
  return paths;
}

}  // namespace rsp::proto
