#include "core/pipeline/slam_pipeline.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <string>

#include "core/common/validate.h"
#include "core/filter/ekf_slam.h"
#include "core/filter/fastslam2.h"
#include "core/filter/localization_filter.h"
#include "core/filter/mpf_slam.h"
#include "core/observation/range_bearing_model.h"
#include "core/smoother/smoother_slam.h"

namespace rsp::core {
namespace {

constexpr double kMaxCoordinateM = 1e7;      // Beyond any map frame (UTM northings are < 1e7).
constexpr double kMaxInitialVariance = 1e8;  // A 10 km sigma.

}  // namespace

SlamPipeline::SlamPipeline(const PipelineOptions& options, PipelineStages stages)
    : options_(options), stages_(std::move(stages)), monitor_(options.consistency) {}

Status ValidateInitialPose(const PoseEstimate& initial) {
  if (!initial.pose.IsFinite() || !initial.covariance.allFinite()) {
    return Status::InvalidArgument("initial pose or covariance is not finite");
  }
  // Finite is not enough: the filters multiply these, and 1e308 squared is Inf.
  if (std::abs(initial.pose.x) > kMaxCoordinateM || std::abs(initial.pose.y) > kMaxCoordinateM ||
      initial.covariance.cwiseAbs().maxCoeff() > kMaxInitialVariance) {
    return Status::InvalidArgument(
        "initial pose must lie within 1e7 m of the origin and its covariance entries be at most "
        "1e8 (m^2, rad^2)");
  }
  return Status::Ok();
}

Status SlamPipeline::Create(const PipelineOptions& options, const PoseEstimate& initial,
                            std::unique_ptr<SlamPipeline>* pipeline, const StartingMap& map) {
  ValidPipelineOptions valid;
  RSP_RETURN_IF_ERROR(ValidPipelineOptions::Make(options, &valid));
  return Create(valid, initial, pipeline, map);
}

Status SlamPipeline::Create(const ValidPipelineOptions& valid, const PoseEstimate& initial,
                            std::unique_ptr<SlamPipeline>* pipeline, const StartingMap& map) {
  const PipelineOptions& options = *valid;
  RSP_RETURN_IF_ERROR(ValidateInitialPose(initial));
  RSP_RETURN_IF_ERROR(ValidateSavedLandmarks(map.landmarks));
  if (map.mode == MapMode::kMapping && !map.landmarks.empty()) {
    return Status::InvalidArgument("a mapping session starts without a map");
  }
  if (map.pose_unknown && map.mode != MapMode::kLocalization) {
    return Status::InvalidArgument("only a localization session may start without a pose");
  }
  if (map.mode == MapMode::kContinue && options.algorithm == Algorithm::kSmoother) {
    return Status::InvalidArgument(
        "the smoother cannot continue a saved map (it keeps no "
        "trajectory of it): continue it with ekf, mpf or fastslam2");
  }
  if (map.mode == MapMode::kContinue &&
      static_cast<int>(map.landmarks.size()) > options.maintenance.max_landmarks) {
    return Status::InvalidArgument("the map has " + std::to_string(map.landmarks.size()) +
                                   " landmarks, more than maintenance.max_landmarks (" +
                                   std::to_string(options.maintenance.max_landmarks) + ")");
  }
  *pipeline = std::make_unique<SlamPipeline>(options, MakePipelineStages(options, initial, map));
  return Status::Ok();
}

Status SlamPipeline::Reject(Status status) {
  ++counts_.rejected_inputs;
  return status;
}

Status SlamPipeline::AdmitTime(double time) {
  // Past this (robot seconds, ~300 years) a time is a glitch, however many agree on it.
  constexpr double kMaxRobotTime = 1e10;
  if (std::isfinite(time) && std::abs(time) > kMaxRobotTime) {
    return Status::InvalidArgument("time " + std::to_string(time) + " is beyond " +
                                   std::to_string(kMaxRobotTime) + " s: rejected");
  }
  std::optional<double> newest = motion_time_;
  if (last_observation_time_ && (!newest || *last_observation_time_ > *newest)) {
    newest = last_observation_time_;
  }
  const double bound = options_.max_time_jump_s;
  if (!newest || !std::isfinite(time) || time - *newest <= bound) {
    jump_.reset();  // In step with the inputs before: a lone jump was a glitch.
    return Status::Ok();
  }
  if (jump_ && std::abs(time - jump_->newest) <= bound) {
    ++jump_->inputs;
    jump_->newest = std::max(jump_->newest, time);
  } else {
    jump_ = UnconfirmedJump{time, 1};
  }
  if (jump_->inputs < options_.time_jump_confirmations) {
    return Status::InvalidArgument(
        "time " + std::to_string(time) + " jumps " + std::to_string(time - *newest) +
        " s past the newest input, more than max_time_jump_s (" + std::to_string(bound) +
        "): rejected until " + std::to_string(options_.time_jump_confirmations) +
        " inputs in a row confirm it (" + std::to_string(jump_->inputs) + " so far)");
  }
  // Confirmed: a gap. A held control says nothing about it; odometry poses still measure it.
  jump_.reset();
  ++counts_.time_gaps;
  last_control_.reset();
  return Status::Ok();
}

Status SlamPipeline::CheckMotionSource(MotionSource source) const {
  if (!motion_source_ || *motion_source_ == source) return Status::Ok();
  return Status::FailedPrecondition(
      source == MotionSource::kControls
          ? "this session's motion comes from odometry poses: a control is rejected"
          : "this session's motion comes from controls: an odometry pose is rejected");
}

Status SlamPipeline::AddOdometry(const OdometryPose& odometry) {
  // In this order: an input of the other kind must not count toward a time jump.
  if (Status status = CheckMotionSource(MotionSource::kOdometry); !status.ok()) {
    return Reject(status);
  }
  if (Status status = AdmitTime(odometry.time); !status.ok()) return Reject(status);
  std::optional<Increment> increment;
  if (Status status = odometry_.Add(odometry, &increment); !status.ok()) return Reject(status);
  motion_source_ = MotionSource::kOdometry;
  ++counts_.odometry;
  if (!increment || !motion_time_) {
    // The first pose only starts the clock; observations before it are applied without motion.
    StartClock(odometry.time);
    return Status::Ok();
  }
  MotionRate rate;
  rate.kind = MotionRate::Kind::kOdometry;
  rate.whole = *increment;
  rate.span = odometry.time - *motion_time_;
  ApplyMotion(odometry.time, rate.whole, rate);
  return Status::Ok();
}

Status SlamPipeline::AddControl(const ControlInput& control) {
  if (!std::isfinite(control.time) || !control.u.allFinite()) {
    return Reject(Status::InvalidArgument("control time or value is not finite"));
  }
  if (Status status = CheckMotionSource(MotionSource::kControls); !status.ok()) {
    return Reject(status);
  }
  if (Status status = AdmitTime(control.time); !status.ok()) return Reject(status);
  if (last_control_ && control.time <= last_control_->time) {
    return Reject(Status::FailedPrecondition("control time " + std::to_string(control.time) +
                                             " does not advance past " +
                                             std::to_string(last_control_->time)));
  }
  motion_source_ = MotionSource::kControls;
  ++counts_.controls;
  const std::optional<ControlInput> held = last_control_;  // A control holds until the next one.
  last_control_ = control;
  MotionRate rate;
  rate.kind = MotionRate::Kind::kControl;
  rate.u = control.u;
  if (!held || !motion_time_) {
    StartClock(control.time);
    rate_ = rate;
    return Status::Ok();
  }
  ApplyMotion(control.time,
              stages_.motion_model->ToIncrement(held->u, control.time - *motion_time_), rate);
  return Status::Ok();
}

void SlamPipeline::StartClock(double time) {
  filter_time_ = std::max(filter_time_.value_or(time), time);
  motion_time_ = time;
  Flush();
}

Increment SlamPipeline::RateOver(double dt) const {
  switch (rate_.kind) {
    case MotionRate::Kind::kOdometry:
      return {rate_.whole.distance * dt / rate_.span, rate_.whole.dtheta * dt / rate_.span};
    case MotionRate::Kind::kControl:
      return stages_.motion_model->ToIncrement(rate_.u, dt);
    case MotionRate::Kind::kNone:
      break;
  }
  return {};
}

void SlamPipeline::ApplyMotion(double t_end, const Increment& whole, const MotionRate& rate) {
  const Increment remaining{whole.distance - extrapolated_.distance,
                            whole.dtheta - extrapolated_.dtheta};
  extrapolated_ = {};
  motion_time_ = t_end;
  rate_ = rate;
  if (t_end > *filter_time_) {
    const double span = t_end - *filter_time_;
    AdvanceTo(t_end, [&](double dt) {
      return Increment{remaining.distance * dt / span, remaining.dtheta * dt / span};
    });
    return;
  }
  // The estimate was extrapolated past t_end: correct it to the known motion at once, then
  // extrapolate again from t_end with the new rate.
  Predict(remaining, 0.0);
  const Increment ahead = RateOver(*filter_time_ - t_end);
  Predict(ahead, 0.0);
  extrapolated_ = ahead;
}

Status SlamPipeline::AddScan(const LaserScan& scan) {
  if (!std::isfinite(scan.time)) return Reject(Status::InvalidArgument("scan time is not finite"));
  if (Status status = AdmitTime(scan.time); !status.ok()) return Reject(status);
  ObservationSet observations;
  {
    ScopedStageTimer timer(&times_.extraction);
    if (Status status = stages_.extractor->Extract(scan, &observations); !status.ok()) {
      return Reject(status);
    }
  }
  RSP_RETURN_IF_ERROR(Admit(observations, /*from_outside=*/false));
  ++counts_.scans;
  counts_.fused_detections += observations.fused_detections;
  return Status::Ok();
}

Status SlamPipeline::AddObservations(const ObservationSet& observations) {
  return Admit(observations, /*from_outside=*/true);
}

Status SlamPipeline::Admit(const ObservationSet& input, bool from_outside) {
  if (!std::isfinite(input.time)) {
    return Reject(Status::InvalidArgument("observation time is not finite"));
  }
  if (Status status = AdmitTime(input.time); !status.ok()) return Reject(status);
  for (size_t i = 0; i < input.observations.size(); ++i) {
    const RangeBearing& z = input.observations[i];
    const bool finite = std::isfinite(z.range) && std::isfinite(z.bearing) &&
                        std::isfinite(z.diameter) && z.covariance.allFinite();
    if (!finite || z.range <= 0.0 || z.covariance(0, 0) <= 0.0 ||
        z.covariance.determinant() <= 0.0) {
      return Reject(Status::InvalidArgument(
          "observation " + std::to_string(i) +
          " needs a finite positive range, finite bearing and positive-definite covariance"));
    }
  }
  // Pre-extracted observations: only what the sensor's configured limits allow (a dataset's
  // detector may see farther). Our own extractor already kept to them (a cylinder's centre may
  // lie a radius beyond its last return).
  ObservationSet set{input.time, {}};
  int64_t out_of_range = 0;
  for (const RangeBearing& z : input.observations) {
    if (!from_outside ||
        (z.range >= options_.laser.min_range_m && z.range <= options_.laser.max_range_m)) {
      set.observations.push_back(z);
    } else {
      ++out_of_range;
    }
  }
  if (last_observation_time_ && set.time <= *last_observation_time_) {
    return Reject(Status::FailedPrecondition("observation time " + std::to_string(set.time) +
                                             " does not advance past " +
                                             std::to_string(*last_observation_time_)));
  }
  if (filter_time_ && set.time < *filter_time_ - options_.max_observation_lag_s) {
    return Reject(Status::FailedPrecondition(
        "observation time " + std::to_string(set.time) + " is more than max_observation_lag_s " +
        "behind the filter time " + std::to_string(*filter_time_)));
  }
  last_observation_time_ = set.time;
  ++counts_.observation_sets;
  counts_.out_of_range_observations += out_of_range;  // Only for admitted sets: once each.
  if (!filter_time_ || set.time <= *filter_time_) {
    Correct(set);  // Within the allowed lag: applied at the current state.
    return Status::Ok();
  }
  if (options_.scan_timing == ScanTiming::kExtrapolate && rate_.kind != MotionRate::Kind::kNone &&
      pending_.empty() && set.time - *motion_time_ <= options_.max_extrapolation_s) {
    const double dt = set.time - *filter_time_;
    const Increment ahead = RateOver(dt);
    Predict(ahead, dt);
    extrapolated_.distance += ahead.distance;
    extrapolated_.dtheta += ahead.dtheta;
    filter_time_ = set.time;
    Correct(set);
    return Status::Ok();
  }
  pending_.push_back(set);
  while (static_cast<int>(pending_.size()) > options_.max_pending_observation_sets) {
    ++counts_.applied_without_motion;
    Correct(pending_.front());
    pending_.pop_front();
  }
  return Status::Ok();
}

void SlamPipeline::Flush() {
  while (!pending_.empty()) {
    ++counts_.applied_without_motion;
    Correct(pending_.front());
    pending_.pop_front();
  }
}

void SlamPipeline::Finish() {
  Flush();
  stages_.filter->Finish();
}

void SlamPipeline::AdvanceTo(double t_end, const std::function<Increment(double)>& increment_over) {
  // The filter's clock where the motion starts (a smoother stamps keyframes with it).
  stages_.filter->SetTime(*filter_time_);
  while (!pending_.empty() && pending_.front().time <= t_end) {
    const double dt = pending_.front().time - *filter_time_;
    if (dt > 0.0) {
      Predict(increment_over(dt), dt);
      filter_time_ = pending_.front().time;
    }
    Correct(pending_.front());
    pending_.pop_front();
  }
  const double dt = t_end - *filter_time_;
  if (dt > 0.0) Predict(increment_over(dt), dt);
  filter_time_ = t_end;
}

void SlamPipeline::Predict(const Increment& increment, double dt) {
  ScopedStageTimer timer(&times_.prediction);
  stages_.filter->Predict(increment, dt);
  if (stages_.revisits) stages_.revisits->Move(*stages_.motion_model, increment);
}

void SlamPipeline::Correct(const ObservationSet& set) {
  const int observations = static_cast<int>(set.observations.size());
  stages_.filter->SetTime(time());
  if (stages_.relocalizer && !stages_.relocalizer->locked()) {
    // Lost on the map: the scan serves the search (association's work, timed as such).
    ScopedStageTimer timer(&times_.association);
    if (const auto found =
            stages_.relocalizer->Search(set.time, set.observations, stages_.filter->pose().pose)) {
      [[maybe_unused]] const Status reset = stages_.filter->ResetPose(*found);
      assert(reset.ok());  // The localization filter takes any finite pose.
    }
    ++counts_.corrections;
    counts_.observations += observations;
    counts_.unmatched += observations;
    return;
  }
  Association association;
  std::vector<Eigen::Vector2d> whitened;
  std::optional<Revisit> revisit;
  {
    ScopedStageTimer timer(&times_.association);
    association = stages_.association->Associate(set.observations, *stages_.filter);
    if (stages_.revisits) {
      revisit = stages_.revisits->Observe(set.time, set.observations, association, *stages_.filter);
      if (revisit) association = ApplyRevisit(*revisit, set.observations);
    }
    whitened.reserve(association.matches.size());
    for (const Match& match : association.matches) {
      whitened.push_back(WhitenedInnovation(set.observations[match.observation],
                                            stages_.filter->PredictObservation(match.landmark_id)));
    }
  }
  {
    ScopedStageTimer timer(&times_.update);
    if (!stages_.filter->Update(set.observations, association.matches).ok()) {
      // The association stage paired something the filter does not map: a defect of that
      // stage, counted; the scan's correction is dropped whole.
      ++counts_.invalid_associations;
      return;
    }
  }
  if (revisit) {
    // The recent landmarks the revisit found to be old ones, dropped (see ApplyRevisit; done
    // already where the filter took the pose).
    for (const auto& [keep, drop] : revisit->doubles) {
      stages_.maintenance->Merge(keep, drop, stages_.filter.get(), /*fuse=*/false);
    }
    last_revisit_ = revisit->description;
    monitor_.AddCorrection(revisit->correction_m, "a recognised revisit");
  }
  Monitor(set.observations, association, whitened);
  if (!stages_.map_fixed) {
    ScopedStageTimer timer(&times_.maintenance);
    const int64_t merged = stages_.maintenance->counts().merged;
    const Eigen::Vector2d before = stages_.filter->pose().pose.translation();
    stages_.maintenance->Maintain(set.observations, association, stages_.filter.get());
    if (stages_.maintenance->counts().merged > merged) {
      monitor_.AddCorrection((stages_.filter->pose().pose.translation() - before).norm(),
                             "a merge of doubles");
    }
  }
  if (stages_.relocalizer) {
    // The map landmarks the estimate says are in view: a wrong pose sees few of them.
    int expected = 0;
    for (const int64_t id : stages_.filter->LandmarksNearSensor(options_.laser.max_range_m)) {
      expected += stages_.maintenance->InView(stages_.filter->PredictObservation(id).z_hat);
    }
    stages_.relocalizer->Check(set.time, observations, expected,
                               static_cast<int>(association.matches.size()));
  }
  ++counts_.corrections;
  counts_.observations += observations;
  counts_.matched += static_cast<int64_t>(association.matches.size());
  counts_.unmatched += static_cast<int64_t>(association.unmatched.size());
}

Association SlamPipeline::ApplyRevisit(const Revisit& revisit,
                                       const std::vector<RangeBearing>& scan) {
  // The pose is off by more than its covariance admits: widened by the correction first.
  const double position2 = revisit.correction_m * revisit.correction_m;
  stages_.filter->InflatePoseCovariance(
      Eigen::Vector3d(position2, position2, revisit.correction_rad * revisit.correction_rad)
          .asDiagonal());
  if (stages_.filter->ObservePose(revisit.pose).ok()) {
    // The EKF took the pose where the old landmarks put it, exactly (linear), and the scan is
    // associated again from there. The doubles are dropped, not fused: they were mapped from
    // the drifted pose, with correlations too small to say so (fused, they drag the old
    // landmarks and the heading with them: the blind-loop test's final error 0.4 -> 0.8 m).
    for (const auto& [keep, drop] : revisit.doubles) {
      stages_.maintenance->Merge(keep, drop, stages_.filter.get(), /*fuse=*/false);
    }
    return stages_.association->Associate(scan, *stages_.filter);
  }
  // Elsewhere (the smoother) the batch update with the matched old landmarks moves it, and
  // the full optimization that a match to old landmarks starts.
  const int observations = static_cast<int>(scan.size());
  Association association;
  association.matches = revisit.matches;
  std::vector<bool> matched(observations, false);
  for (const Match& match : revisit.matches) matched[match.observation] = true;
  for (int k = 0; k < observations; ++k) {
    if (!matched[k]) association.unmatched.push_back(k);
  }
  return association;
}

void SlamPipeline::Monitor(const std::vector<RangeBearing>& observations,
                           const Association& association,
                           const std::vector<Eigen::Vector2d>& whitened) {
  const int rejected = static_cast<int>(association.rejected.size());
  const PoseEstimate pose = stages_.filter->pose();
  monitor_.SetMapHealth(stages_.maintenance->health());  // As of the scan before.
  monitor_.AddScan(whitened, rejected, pose.pose.IsFinite() && pose.covariance.allFinite());
  const ConsistencyOptions& options = options_.consistency;
  const bool known = options_.association.mode == AssociationMode::kKnownId;
  const int needed = known ? options.recover_after_rejections : options.recover_after_ambiguous;
  if (needed == 0 || stages_.map_fixed) return;  // Localization: the relocalizer's job.
  if (association.matches.size() > association.rejected.size()) {
    run_ = {};
    return;
  }
  for (const Match& match : association.rejected) {
    // The innovation at the updated estimate: what the pose must be able to explain.
    const Eigen::Vector2d nu =
        Innovation(observations[match.observation],
                   stages_.filter->PredictObservation(match.landmark_id).z_hat);
    ++run_.count;
    run_.positive_bearing += nu.y() > 0;
    run_.max_range2 = std::max(run_.max_range2, nu.x() * nu.x());
    run_.max_bearing2 = std::max(run_.max_bearing2, nu.y() * nu.y());
  }
  if (run_.count < needed) return;
  const double agreeing =
      static_cast<double>(std::max(run_.positive_bearing, run_.count - run_.positive_bearing));
  if (known || agreeing >= options.ambiguous_agreement * run_.count) {
    const Eigen::Matrix3d added =
        Eigen::Vector3d(run_.max_range2, run_.max_range2, run_.max_bearing2).asDiagonal();
    if (stages_.filter->InflatePoseCovariance(added)) {
      monitor_.CountRecovery();
    }
  }
  run_ = {};
}

SlamEstimate SlamPipeline::Estimate() const {
  SlamEstimate estimate;
  estimate.time = time();
  estimate.pose = stages_.filter->pose();
  estimate.landmarks = stages_.filter->landmarks();
  for (auto& tentative : stages_.maintenance->tentative()) {
    estimate.landmarks.push_back(std::move(tentative));
  }
  return estimate;
}

namespace {

void PutObservations(const ObservationSet& set, StateWriter* out) {
  out->Put(set.time);
  out->Put<uint64_t>(set.observations.size());
  for (const RangeBearing& z : set.observations) {
    out->Put(z.range);
    out->Put(z.bearing);
    out->Put(z.diameter);
    out->PutMatrix(z.covariance);
    out->Put(z.known_id);
  }
}

bool GetObservations(StateReader* in, ObservationSet* set) {
  uint64_t count = 0;
  if (!in->Get(&set->time) || !in->GetCount(&count, 4 * sizeof(double))) return false;
  set->observations.assign(count, {});
  for (RangeBearing& z : set->observations) {
    Eigen::Matrix2d covariance;
    if (!in->Get(&z.range) || !in->Get(&z.bearing) || !in->Get(&z.diameter) ||
        !in->GetMatrix(&covariance) || !in->Get(&z.known_id)) {
      return false;
    }
    z.covariance = covariance;
  }
  return true;
}

// Every count, in declaration order.
template <typename Counts, typename F>
void ForEachCount(Counts& counts, F&& f) {
  for (auto* count : {&counts.odometry, &counts.controls, &counts.scans, &counts.observation_sets,
                      &counts.corrections, &counts.observations, &counts.out_of_range_observations,
                      &counts.matched, &counts.unmatched, &counts.applied_without_motion,
                      &counts.rejected_inputs, &counts.invalid_associations}) {
    f(count);
  }
}

}  // namespace

void SlamPipeline::ReplaceFilter(std::unique_ptr<SlamFilter> filter) {
  PipelineStages fresh = MakePipelineStages(options_, filter->pose());
  stages_.filter = std::move(filter);
  stages_.maintenance = std::move(fresh.maintenance);
  stages_.revisits = std::move(fresh.revisits);
}

bool SlamPipeline::SaveState(StateWriter* out) const {
  const auto& odometry = odometry_.last();
  out->Put<uint8_t>(odometry.has_value());
  if (odometry) {
    out->Put(odometry->time);
    out->Put(odometry->pose);
  }
  out->Put<uint8_t>(last_control_.has_value());
  if (last_control_) {
    out->Put(last_control_->time);
    out->PutMatrix(last_control_->u);
  }
  out->Put<int8_t>(motion_source_ ? static_cast<int8_t>(*motion_source_) : int8_t{-1});
  out->PutOptional(filter_time_);
  out->PutOptional(motion_time_);
  out->Put(extrapolated_.distance);
  out->Put(extrapolated_.dtheta);
  out->Put(static_cast<uint8_t>(rate_.kind));
  out->Put(rate_.whole.distance);
  out->Put(rate_.whole.dtheta);
  out->Put(rate_.span);
  out->PutMatrix(rate_.u);
  out->PutOptional(last_observation_time_);
  out->Put<uint64_t>(pending_.size());
  for (const ObservationSet& set : pending_) PutObservations(set, out);
  ForEachCount(counts_, [&](const int64_t* count) { out->Put(*count); });
  monitor_.SaveState(out);
  out->Put(run_.count);
  out->Put(run_.positive_bearing);
  out->Put(run_.max_range2);
  out->Put(run_.max_bearing2);
  if (!stages_.filter->SaveState(out)) return false;
  stages_.maintenance->SaveState(out);
  if (stages_.relocalizer) stages_.relocalizer->SaveState(out);
  out->Put(counts_.time_gaps);  // Layout 3.
  out->Put(counts_.fused_detections);
  out->Put<uint8_t>(jump_.has_value());
  if (jump_) {
    out->Put(jump_->newest);
    out->Put(jump_->inputs);
  }
  if (stages_.revisits) {  // Layout 4 (no older session recognises revisits).
    stages_.revisits->SaveState(out);
    out->Put(last_revisit_);
  }
  return true;
}

Status SlamPipeline::LoadState(StateReader* in) {
  uint8_t has_odometry = 0, has_control = 0, rate_kind = 0;
  int8_t source = -1;
  OdometryPose odometry;
  ControlInput control;
  if (!in->Get(&has_odometry) ||
      (has_odometry && (!in->Get(&odometry.time) || !in->Get(&odometry.pose))) ||
      !in->Get(&has_control) ||
      (has_control && (!in->Get(&control.time) || !in->GetMatrix(&control.u))) ||
      !in->Get(&source) || source < -1 || source > 1) {
    return in->Error("pipeline motion inputs");
  }
  odometry_.Restore(has_odometry ? std::optional<OdometryPose>(odometry) : std::nullopt);
  last_control_ = has_control ? std::optional<ControlInput>(control) : std::nullopt;
  motion_source_ = source < 0 ? std::nullopt : std::optional<MotionSource>(MotionSource(source));
  uint64_t pending = 0;
  if (!in->GetOptional(&filter_time_) || !in->GetOptional(&motion_time_) ||
      !in->Get(&extrapolated_.distance) || !in->Get(&extrapolated_.dtheta) ||
      !in->Get(&rate_kind) || rate_kind > 2 || !in->Get(&rate_.whole.distance) ||
      !in->Get(&rate_.whole.dtheta) || !in->Get(&rate_.span) || !in->GetMatrix(&rate_.u) ||
      !in->GetOptional(&last_observation_time_) || !in->GetCount(&pending, sizeof(double))) {
    return in->Error("pipeline clocks");
  }
  rate_.kind = static_cast<MotionRate::Kind>(rate_kind);
  pending_.assign(pending, {});
  for (ObservationSet& set : pending_) {
    if (!GetObservations(in, &set)) return in->Error("pipeline's waiting observations");
  }
  bool counted = true;
  ForEachCount(counts_, [&](int64_t* count) { counted = counted && in->Get(count); });
  if (!counted) return in->Error("pipeline counts");
  if (!monitor_.LoadState(in) || !in->Get(&run_.count) || !in->Get(&run_.positive_bearing) ||
      !in->Get(&run_.max_range2) || !in->Get(&run_.max_bearing2)) {
    return in->Error("consistency monitor");
  }
  RSP_RETURN_IF_ERROR(stages_.filter->LoadState(in));
  if (!stages_.maintenance->LoadState(in)) return in->Error("map maintenance");
  if (stages_.relocalizer && !stages_.relocalizer->LoadState(in)) {
    return in->Error("relocalization");
  }
  monitor_.SetMapHealth(stages_.maintenance->health());
  jump_.reset();
  if (in->layout() >= 3) {
    uint8_t has_jump = 0;
    UnconfirmedJump jump;
    if (!in->Get(&counts_.time_gaps) || !in->Get(&counts_.fused_detections) ||
        !in->Get(&has_jump) || has_jump > 1 ||
        (has_jump && (!in->Get(&jump.newest) || !in->Get(&jump.inputs)))) {
      return in->Error("pipeline's time jump");
    }
    if (has_jump) jump_ = jump;
  }
  if (stages_.revisits && in->layout() >= 4 &&
      (!stages_.revisits->LoadState(in) || !in->Get(&last_revisit_))) {
    return in->Error("revisit recognition");
  }
  return Status::Ok();
}

}  // namespace rsp::core
