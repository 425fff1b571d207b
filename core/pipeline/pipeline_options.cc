#include "core/pipeline/pipeline_options.h"

#include <cmath>

#include "core/common/enum_names.h"
#include "core/common/validate.h"
#include "core/filter/ekf_slam.h"

namespace rsp::core {

namespace {

constexpr EnumName<Algorithm> kAlgorithmNames[] = {{Algorithm::kEkf, "ekf"},
                                                   {Algorithm::kMpf, "mpf"},
                                                   {Algorithm::kFastSlam2, "fastslam2"},
                                                   {Algorithm::kSmoother, "smoother"}};

}  // namespace

std::optional<Algorithm> ParseAlgorithm(const std::string& name) {
  return ParseName(kAlgorithmNames, name);
}

std::string AlgorithmName(Algorithm algorithm) { return NameOf(kAlgorithmNames, algorithm); }

Status ObservationNoiseOptions::Validate() const {
  if (range_sigma_m && !(*range_sigma_m > 0.0 && std::isfinite(*range_sigma_m))) {
    return Status::InvalidArgument("observation_noise.range_sigma_m must be positive");
  }
  if (!(bearing_sigma_rad > 0.0 && std::isfinite(bearing_sigma_rad))) {
    return Status::InvalidArgument("observation_noise.bearing_sigma_rad must be positive");
  }
  return Status::Ok();
}

Eigen::Matrix2d ObservationNoiseOptions::Covariance(const LaserOptions& laser) const {
  const double range_sigma = range_sigma_m.value_or(laser.range_sigma_m);
  return Eigen::Vector2d(range_sigma * range_sigma, bearing_sigma_rad * bearing_sigma_rad)
      .asDiagonal();
}

Status ValidPipelineOptions::Make(PipelineOptions options, ValidPipelineOptions* valid) {
  RSP_RETURN_IF_ERROR(options.Validate());
  valid->options_ = std::move(options);
  return Status::Ok();
}

Status PipelineOptions::Validate() const {
  RSP_RETURN_IF_ERROR(laser.Validate());
  // One scan runs every extractor: a count like any other, bounded.
  RSP_RETURN_IF_ERROR(CheckCount(static_cast<long long>(extractors.size()), 1, kMaxExtractors,
                                 "the number of extractors"));
  for (size_t k = 0; k < extractors.size(); ++k) {
    if (Status status = core::Validate(extractors[k]); !status.ok()) {
      return Status::InvalidArgument("extractors[" + std::to_string(k) + "]." + status.message());
    }
  }
  RSP_RETURN_IF_ERROR(motion.Validate());
  RSP_RETURN_IF_ERROR(association.Validate());
  RSP_RETURN_IF_ERROR(maintenance.Validate());
  RSP_RETURN_IF_ERROR(ekf.Validate());
  // The area's radius as CompressedEkf takes it (0: three times the laser's range).
  if (const auto& c = ekf.compressed;
      c.enabled && (c.area_radius_m > 0 ? c.area_radius_m : 3 * laser.max_range_m) <=
                       laser.max_range_m + c.view_margin_m) {
    return Status::InvalidArgument(
        "ekf.compressed.area_radius_m (0: three times laser.max_range_m) must exceed "
        "laser.max_range_m + ekf.compressed.view_margin_m (" +
        std::to_string(laser.max_range_m + c.view_margin_m) +
        " m): a smaller area would hold less than the laser sees");
  }
  RSP_RETURN_IF_ERROR(particles.Validate());
  RSP_RETURN_IF_ERROR(smoother.Validate());
  RSP_RETURN_IF_ERROR(observation_noise.Validate());
  RSP_RETURN_IF_ERROR(relocalization.Validate());
  RSP_RETURN_IF_ERROR(revisits.Validate());
  if (revisits.enabled && (algorithm == Algorithm::kMpf || algorithm == Algorithm::kFastSlam2)) {
    return Status::InvalidArgument(
        "revisits.enabled: the particle filters keep a map per particle, which one match "
        "cannot correct; revisit recognition is for the ekf and the smoother");
  }
  RSP_RETURN_IF_ERROR(calibration.Validate());
  RSP_RETURN_IF_ERROR(consistency.Validate());
  RSP_RETURN_IF_ERROR(CheckNonNegative(max_observation_lag_s, "max_observation_lag_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(max_extrapolation_s, "max_extrapolation_s"));
  RSP_RETURN_IF_ERROR(CheckPositive(max_time_jump_s, "max_time_jump_s"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(fuse_detections_within_m, "fuse_detections_within_m"));
  RSP_RETURN_IF_ERROR(CheckCount(time_jump_confirmations, 1, 1000, "time_jump_confirmations"));
  return CheckCount(max_pending_observation_sets, 0, 10000, "max_pending_observation_sets");
}

size_t EstimatePeakMemoryBytes(const PipelineOptions& options) {
  const double landmarks = options.maintenance.max_landmarks;
  const double particles = options.particles.pose_particles;
  double filter = 0.0;
  switch (options.algorithm) {
    case Algorithm::kEkf: {
      // The covariance's capacity after growing (EkfSlam::memory_bytes), and one update's copy.
      const double dimension = EkfSlam::kRobot + 2.0 * landmarks;
      filter = 3.25 * sizeof(double) * dimension * dimension;
      break;
    }
    case Algorithm::kMpf:  // One pose filter, a small filter per landmark; two generations.
      filter = 2.0 * particles * (sizeof(Pose2) + sizeof(double)) +
               2.0 * landmarks *
                   (options.particles.landmark_particles * (sizeof(Eigen::Vector2d) + 8.0) + 160.0);
      break;
    case Algorithm::kFastSlam2:  // Every particle's map distinct (no sharing), two generations.
      filter = 2.0 * particles * (landmarks * (6.0 * sizeof(double) + 8.0) + 256.0);
      break;
    case Algorithm::kSmoother:  // Grows with the trajectory, not bounded by the map: the graph
      // at a day's keyframes (10 Hz, 8 h), each with a few sightings; twice while optimizing.
      filter = 2.0 * 288000.0 * (3.0 * sizeof(SightingFactor) + 200.0);
      break;
  }
  // Tentative landmarks, the landmark index, one scan's extraction buffers.
  const double rest = landmarks * 400.0 + 64.0 * options.laser.beam_count + (1 << 20);
  return static_cast<size_t>(filter + rest);
}

}  // namespace rsp::core
