#ifndef RSP_CORE_PIPELINE_PIPELINE_OPTIONS_H_
#define RSP_CORE_PIPELINE_PIPELINE_OPTIONS_H_

#include <optional>
#include <string>
#include <vector>

#include "core/association/associations.h"
#include "core/filter/ekf_slam.h"
#include "core/filter/particles.h"
#include "core/map/map_maintenance.h"
#include "core/map/relocalizer.h"
#include "core/map/revisit_recognizer.h"
#include "core/motion/calibration.h"
#include "core/motion/motion_model.h"
#include "core/pipeline/consistency_monitor.h"
#include "core/sensor/extractors.h"
#include "core/smoother/pose_graph.h"

// What a session's config holds, one options struct per stage (each beside its component),
// gathered here with the pipeline's own.
namespace rsp::core {

// EKF SLAM (Dissanayake et al. 2001), MPF SLAM (Yuen & MacDonald 2004), FastSLAM 2.0
// (Montemerlo et al. 2003).
enum class Algorithm { kEkf, kMpf, kFastSlam2, kSmoother };

// Parses "ekf", "mpf", "fastslam2" and "smoother".
std::optional<Algorithm> ParseAlgorithm(const std::string& name);
std::string AlgorithmName(Algorithm algorithm);

// How a scan newer than the last odometry is brought to its own time.
enum class ScanTiming {
  // Predict to the scan's time at once with the last odometry rate (the held control, for
  // velocity/Ackermann input), update, and apply the rest of the motion when the odometry that
  // covers the scan arrives: no waiting, the same total motion.
  kExtrapolate,
  // Wait for the odometry that covers the scan and interpolate to its time: exact, but the
  // update waits for the next odometry sample.
  kInterpolate,
};

// Noise of pre-extracted observations (a dataset's detections) that arrive without their own
// covariance.
struct ObservationNoiseOptions {
  std::optional<double> range_sigma_m;  // Unset: the laser's range_sigma_m.
  double bearing_sigma_rad = 0.01;

  Status Validate() const;
  Eigen::Matrix2d Covariance(const LaserOptions& laser) const;  // Over (range, bearing).
};

// Everything the paper's RSP configuration file holds, one struct per stage.
// Extractors a session may run on each scan (one per kind of landmark is the use).
inline constexpr int kMaxExtractors = 16;

struct PipelineOptions {
  Algorithm algorithm = Algorithm::kEkf;
  LaserOptions laser;
  std::vector<ExtractorOptions> extractors = {CylinderExtractorOptions{}};  // In scan order.
  // Detections by several extractors closer than this (m) are one object, fused (see
  // MakeFeatureExtractor); 0: never fused.
  double fuse_detections_within_m = 0.3;
  MotionModelOptions motion;
  AssociationOptions association;
  MapMaintenanceOptions maintenance;
  EkfOptions ekf;             // The EKF.
  ParticleOptions particles;  // MPF and FastSLAM 2.0.
  SmootherOptions smoother;   // The smoother.
  ObservationNoiseOptions observation_noise;
  RelocalizationOptions relocalization;  // Localization sessions.
  RevisitOptions revisits;               // Mapping with the EKF or the smoother.
  CalibrationOptions calibration;        // Online odometry and range-bias calibration.
  ConsistencyOptions consistency;        // The consistency monitor and its recovery.
  double max_observation_lag_s = 0.1;  // Older observations than this behind the filter: rejected.
  ScanTiming scan_timing = ScanTiming::kExtrapolate;
  double max_extrapolation_s = 0.05;  // Farther past the last odometry, a scan waits for it.
  // An input this much newer than the newest one so far is rejected alone (a clock glitch must
  // not make every later input "going backwards"); robot time, seconds.
  double max_time_jump_s = 30.0;
  // A jump past max_time_jump_s is accepted once this many inputs in a row agree on the new
  // time (each within max_time_jump_s of the one before): a robot that paused, a link that
  // stalled. The motion over the gap is not predicted from a held control; it is counted.
  int time_jump_confirmations = 3;
  int max_pending_observation_sets =
      10;  // Waiting for odometry to cover them; beyond: applied now.

  Status Validate() const;
};

// PipelineOptions that passed Validate(): what a pipeline and a session are built from, so that
// a config is checked once, where it enters (the server's CreateSession, a restore, a client's
// config file), and passed on as this type.
class ValidPipelineOptions {
 public:
  ValidPipelineOptions() = default;  // The defaults, which are valid (tested).
  // INVALID_ARGUMENT naming the field when `options` do not validate; `valid` is then unchanged.
  static Status Make(PipelineOptions options, ValidPipelineOptions* valid);

  const PipelineOptions& operator*() const { return options_; }
  const PipelineOptions* operator->() const { return &options_; }

 private:
  PipelineOptions options_;
};

// The most memory a pipeline with these options can come to hold (its filter at
// maintenance.max_landmarks, with the copies an update or a resampling makes), for a server's
// memory budget. An upper estimate from the filters' own layouts, not a measurement.
size_t EstimatePeakMemoryBytes(const PipelineOptions& options);

}  // namespace rsp::core

#endif  // RSP_CORE_PIPELINE_PIPELINE_OPTIONS_H_
