// MPF SLAM step functions. Symbols (Yuen & MacDonald 2004):
//   x_i, w_i   robot pose particles and their log weights (i < N_L)
//   l_k, v_k   one landmark's position particles and their log weights (k < N_m)
//   z, R       an observation (range, bearing) and its covariance
//   S          the covariance of z given one (x_i, l_k) pair: R plus both filters' kernel spread
//   H_r, H_l   measurement Jacobians at the filters' means
#include "core/filter/mpf_slam.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>

namespace rsp::core {

MpfSlam::MpfSlam(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                 const MotionNoiseOptions& noise, const ObservationModel& sensor,
                 const ParticleOptions& particles, double grid_cell_m,
                 const CalibrationSetup& calibration)
    : ParticleFilter(std::move(motion_model), noise, sensor, particles, grid_cell_m, calibration),
      noise_law_(MakeNoiseDistribution(particles.noise)),
      budget_(particles) {
  const int n = options_.pose_particles;
  poses_.reserve(n);
  for (int i = 0; i < n; ++i) {
    poses_.push_back(
        Pose2::FromVector(initial.pose.vector() + SampleGaussian(initial.covariance, random_)));
  }
  if (calibration_.options.odometry) {
    for (int i = 0; i < n; ++i) {
      calibrations_.push_back(SampleCalibrationPrior(calibration_.options, random_));
    }
  }
  pose_log_weights_.assign(n, -std::log(static_cast<double>(n)));
  pose_ = WeightedPoseMoments(poses_, pose_log_weights_);
}

void MpfSlam::Predict(const Increment& increment, double dt) {
  // Each particle moves by its own draw of the increment noise (paper Eq. 3 scaled by kappa)
  // plus the per-second floor, from the configured law, so the cloud takes the motion model's
  // non-Gaussian shape.
  const Eigen::Matrix2d M = noise_.kappa * IncrementCovariance(increment, noise_);
  const double distance_sigma = std::sqrt(M(0, 0)), dtheta_sigma = std::sqrt(M(1, 1));
  const double position_sigma = std::sqrt(noise_.kappa * noise_.position_var_per_s * dt);
  const double heading_sigma = std::sqrt(noise_.kappa * noise_.heading_var_per_s * dt);
  travel_ += std::abs(increment.distance);
  turn_ += std::abs(increment.dtheta);
  for (size_t i = 0; i < poses_.size(); ++i) {
    Pose2& pose = poses_[i];
    Increment moved_by = increment;
    if (!calibrations_.empty()) {
      WalkCalibration(calibration_.options, dt, random_, &calibrations_[i]);
      moved_by = Calibrate(increment, dt, calibrations_[i], calibration_.turn_bias_per_second);
    }
    const Increment noisy{moved_by.distance + distance_sigma * noise_law_->Sample(random_),
                          moved_by.dtheta + dtheta_sigma * noise_law_->Sample(random_)};
    Pose2 moved = motion_model_->Apply(pose, noisy).pose;
    moved.x += position_sigma * noise_law_->Sample(random_);
    moved.y += position_sigma * noise_law_->Sample(random_);
    moved.theta = WrapAngle(moved.theta + heading_sigma * noise_law_->Sample(random_));
    pose = moved;
  }
  pose_ = WeightedPoseMoments(poses_, pose_log_weights_);
}

Status MpfSlam::Update(const std::vector<RangeBearing>& observations,
                       const std::vector<Match>& matches) {
  RSP_RETURN_IF_ERROR(
      CheckMatches(observations, matches, [&](int64_t id) { return catalog_.Contains(id); }));
  if (matches.empty()) return Status::Ok();
  const auto start = std::chrono::steady_clock::now();
  const int n_pose = static_cast<int>(poses_.size());
  const double h_pose = KernelBandwidth(n_pose, 3);
  const double h_landmark = KernelBandwidth(options_.landmark_particles, 2);
  std::vector<double> pose_log_likelihood(n_pose, 0.0);
  std::vector<double> pair(options_.landmark_particles);
  // by_landmark[k][i]: pose particle i's prior log weight plus the log likelihood of pair (i, k).
  std::vector<std::vector<double>> by_landmark(options_.landmark_particles,
                                               std::vector<double>(n_pose));

  for (const Match& match : matches) {
    const RangeBearing& z = observations[match.observation];
    LandmarkFilter& landmark = landmark_filters_.at(match.landmark_id);
    const PointMoments moments = WeightedPointMoments(landmark.positions, landmark.log_weights);
    Eigen::Matrix<double, 2, 3> H_r;
    Eigen::Matrix2d H_l;
    sensor_->Predict(pose_.mean, moments.mean, &H_r, &H_l);
    // Each particle stands for a kernel of its filter's spread (regularised particle filter), so
    // ten landmark particles still give a smooth likelihood.
    Eigen::Matrix2d S = z.covariance +
                        h_landmark * h_landmark * H_l * moments.covariance * H_l.transpose() +
                        h_pose * h_pose * H_r * pose_.covariance * H_r.transpose();
    S = 0.5 * (S + S.transpose());
    const Eigen::Matrix2d S_inverse = S.inverse();
    const double log_det_S = std::log(S.determinant());

    // One pass over the N_L x N_m pairs gives both marginals: the pose side sums over the
    // landmark particles, the landmark side over the pose particles (with the prior weights).
    for (int i = 0; i < n_pose; ++i) {
      for (int k = 0; k < options_.landmark_particles; ++k) {
        const Eigen::Vector2d z_hat =
            sensor_->Predict(poses_[i], landmark.positions[k], nullptr, nullptr);
        const Eigen::Vector2d residual(z.range - z_hat.x(), WrapAngle(z.bearing - z_hat.y()));
        const double log_p = noise_law_->LogDensity2(residual.dot(S_inverse * residual), log_det_S);
        pair[k] = landmark.log_weights[k] + log_p;
        by_landmark[k][i] = pose_log_weights_[i] + log_p;
      }
      pose_log_likelihood[i] += LogSumExp(pair);
    }
    const double share = SightingShare(landmark, z.range);
    for (int k = 0; k < options_.landmark_particles; ++k) {
      landmark.log_weights[k] += share * LogSumExp(by_landmark[k]);
    }
    landmark.travel_at_sighting = travel_;
    landmark.turn_at_sighting = turn_;
    NormalizeLogWeights(&landmark.log_weights);
    if (EffectiveSampleSize(landmark.log_weights) <
        options_.resample_ess_fraction * options_.landmark_particles) {
      ResampleLandmark(&landmark);
    }
    catalog_.SetMoments(match.landmark_id,
                        WeightedPointMoments(landmark.positions, landmark.log_weights));
    catalog_.CountSighting(match.landmark_id);
  }

  for (int i = 0; i < n_pose; ++i) pose_log_weights_[i] += pose_log_likelihood[i];
  NormalizeLogWeights(&pose_log_weights_);
  budget_.RecordSince(n_pose, start);
  // Resample when the weights degenerate, or to the count the time budget now allows.
  if (EffectiveSampleSize(pose_log_weights_) < options_.resample_ess_fraction * n_pose ||
      budget_.Resizes(n_pose)) {
    ResamplePoses(budget_.Count(n_pose));
  }
  pose_ = WeightedPoseMoments(poses_, pose_log_weights_);
  return Status::Ok();
}

void MpfSlam::ResamplePoses(int count) {
  const std::vector<int> parents = SystematicResample(pose_log_weights_, random_, count);
  std::vector<Pose2> resampled(count);
  for (int i = 0; i < count; ++i) resampled[i] = poses_[parents[i]];
  poses_.swap(resampled);
  if (!calibrations_.empty()) {
    std::vector<Calibration> kept(count);
    for (int i = 0; i < count; ++i) kept[i] = calibrations_[parents[i]];
    calibrations_.swap(kept);
    RejuvenateCalibrations(&calibrations_, random_);
  }
  pose_log_weights_.assign(count, -std::log(static_cast<double>(count)));
}

double MpfSlam::SightingShare(const LandmarkFilter& landmark, double range) const {
  if (options_.independent_sighting_m <= 0.0) return 1.0;
  // The motion's displacement at the landmark: travel, and the turn swept at its range.
  const double moved = (travel_ - landmark.travel_at_sighting) +
                       std::abs(range) * (turn_ - landmark.turn_at_sighting);
  return std::min(1.0, moved / options_.independent_sighting_m);
}

MpfSlam::LandmarkFilter MpfSlam::NewLandmarkFilter() const {
  LandmarkFilter filter;
  filter.positions.reserve(options_.landmark_particles);
  filter.log_weights.assign(options_.landmark_particles,
                            -std::log(static_cast<double>(options_.landmark_particles)));
  filter.travel_at_sighting = travel_;
  filter.turn_at_sighting = turn_;
  return filter;
}

void MpfSlam::ResampleLandmark(LandmarkFilter* filter) {
  // A landmark has no process noise, so copies of one particle would stay identical forever:
  // resample, then shrink towards the mean and jitter (Liu & West 2001), which keeps the
  // filter's mean and covariance while restoring diversity.
  const int n = options_.landmark_particles;
  const PointMoments moments = WeightedPointMoments(filter->positions, filter->log_weights);
  const double h = KernelBandwidth(n, 2);
  const double shrink = std::sqrt(1.0 - h * h);
  const std::vector<int> parents = SystematicResample(filter->log_weights, random_);
  std::vector<Eigen::Vector2d> resampled(n);
  for (int k = 0; k < n; ++k) {
    resampled[k] = shrink * filter->positions[parents[k]] + (1.0 - shrink) * moments.mean +
                   SampleGaussian(Eigen::Matrix2d(h * h * moments.covariance), random_);
  }
  filter->positions.swap(resampled);
  filter->log_weights.assign(n, -std::log(static_cast<double>(n)));
}

int64_t MpfSlam::AddLandmark(const RangeBearing& observation) {
  // Each particle is one pose particle (drawn by weight) seeing one draw of the observation.
  const int n = options_.landmark_particles;
  LandmarkFilter filter = NewLandmarkFilter();
  const std::vector<int> parents = SystematicResample(pose_log_weights_, random_);
  for (int k = 0; k < n; ++k) {
    const Pose2& pose = poses_[parents[(k * static_cast<int>(poses_.size())) / n]];
    const Eigen::Vector2d z = Eigen::Vector2d(observation.range, observation.bearing) +
                              SampleGaussian(observation.covariance, random_);
    filter.positions.push_back(sensor_->Invert(pose, z, nullptr, nullptr));
  }
  const int64_t id = catalog_.Add(observation.known_id,
                                  WeightedPointMoments(filter.positions, filter.log_weights));
  landmark_filters_.emplace(id, std::move(filter));
  return id;
}

Status MpfSlam::SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  if (catalog_.size() > 0) return Status::FailedPrecondition("the MPF already maps landmarks");
  RSP_RETURN_IF_ERROR(ValidateSavedLandmarks(landmarks));
  // Each landmark's particle filter is drawn from its saved Gaussian.
  const int n = options_.landmark_particles;
  for (const LandmarkEstimate& landmark : landmarks) {
    LandmarkFilter filter = NewLandmarkFilter();
    for (int k = 0; k < n; ++k) {
      filter.positions.push_back(landmark.position + SampleGaussian(landmark.covariance, random_));
    }
    catalog_.Insert(landmark, WeightedPointMoments(filter.positions, filter.log_weights));
    landmark_filters_.emplace(landmark.id, std::move(filter));
  }
  return Status::Ok();
}

void MpfSlam::RemoveLandmark(int64_t landmark_id) {
  landmark_filters_.erase(landmark_id);
  catalog_.Remove(landmark_id);
}

size_t MpfSlam::memory_bytes() const {
  const size_t per_landmark =
      options_.landmark_particles * (sizeof(Eigen::Vector2d) + sizeof(double)) + 160;
  return poses_.size() * (sizeof(Pose2) + sizeof(double)) + landmark_filters_.size() * per_landmark;
}

std::optional<double> MpfSlam::effective_sample_size() const {
  return EffectiveSampleSize(pose_log_weights_);
}

bool MpfSlam::SaveState(StateWriter* out) const {
  SaveCatalog(out);
  out->PutEngine(random_);
  out->PutVector(poses_);
  out->PutVector(pose_log_weights_);
  for (const Calibration& c : calibrations_) PutCalibration(c, out);  // None when not calibrating.
  std::vector<int64_t> ids;
  for (const auto& [id, filter] : landmark_filters_) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  out->Put<uint64_t>(ids.size());
  for (const int64_t id : ids) {
    const LandmarkFilter& filter = landmark_filters_.at(id);
    out->Put(id);
    out->Put<uint64_t>(filter.positions.size());
    for (const auto& position : filter.positions) out->PutMatrix(position);
    out->PutVector(filter.log_weights);
  }
  // Layout 6: the odometer the sightings are tempered by, and the budget's cost per particle.
  out->Put(travel_);
  out->Put(turn_);
  out->Put(budget_.cost_per_particle_ms());
  for (const int64_t id : ids) {
    out->Put(landmark_filters_.at(id).travel_at_sighting);
    out->Put(landmark_filters_.at(id).turn_at_sighting);
  }
  return true;
}

Status MpfSlam::LoadState(StateReader* in) {
  uint64_t count = 0;
  if (!LoadCatalog(in) || !in->GetEngine(&random_) || !in->GetVector(&poses_) ||
      !in->GetVector(&pose_log_weights_) || !LoadCalibrations(in) || poses_.empty() ||
      poses_.size() > static_cast<size_t>(options_.pose_particles) ||
      poses_.size() != pose_log_weights_.size() || !in->GetCount(&count, sizeof(int64_t))) {
    return in->Error("MPF pose particles");
  }
  landmark_filters_.clear();
  std::vector<int64_t> ids;  // In the order they were written (sorted).
  for (uint64_t k = 0; k < count; ++k) {
    int64_t id = 0;
    uint64_t particles = 0;
    LandmarkFilter filter;
    if (!in->Get(&id) || !in->GetCount(&particles, 2 * sizeof(double)) ||
        particles != static_cast<uint64_t>(options_.landmark_particles)) {
      return in->Error("MPF landmark filters");
    }
    filter.positions.resize(particles);
    for (auto& position : filter.positions) {
      Eigen::Vector2d read;
      if (!in->GetMatrix(&read)) return in->Error("MPF landmark particles");
      position = read;
    }
    if (!in->GetVector(&filter.log_weights) || filter.log_weights.size() != particles) {
      return in->Error("MPF landmark weights");
    }
    ids.push_back(id);
    landmark_filters_.emplace(id, std::move(filter));
  }
  travel_ = turn_ = 0.0;
  if (in->layout() < 6) return Status::Ok();  // Older snapshots: every sighting counted fully.
  double cost = 0.0;
  if (!in->Get(&travel_) || !in->Get(&turn_) || !in->Get(&cost)) return in->Error("MPF odometer");
  budget_.set_cost_per_particle_ms(cost);
  for (const int64_t id : ids) {
    LandmarkFilter& filter = landmark_filters_.at(id);
    if (!in->Get(&filter.travel_at_sighting) || !in->Get(&filter.turn_at_sighting)) {
      return in->Error("MPF landmark sightings");
    }
  }
  return Status::Ok();
}

bool MpfSlam::LoadCalibrations(StateReader* in) {
  calibrations_.assign(calibration_.options.odometry ? poses_.size() : 0, {});
  for (Calibration& c : calibrations_) {
    if (!GetCalibration(in, &c)) return false;
  }
  return true;
}

std::optional<CalibrationEstimate> MpfSlam::calibration() const {
  if (calibrations_.empty()) return std::nullopt;
  return WeightedCalibration(calibrations_, pose_log_weights_);
}

bool MpfSlam::InflatePoseCovariance(const Eigen::Matrix3d& added) {
  for (Pose2& pose : poses_) {
    pose = Pose2::FromVector(pose.vector() + SampleGaussian(added, random_));
  }
  pose_ = WeightedPoseMoments(poses_, pose_log_weights_);
  return true;
}

}  // namespace rsp::core
