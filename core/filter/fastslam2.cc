// FastSLAM 2.0 step functions. Symbols (Montemerlo et al. 2003; Thrun et al. 2005, table 13.3):
//   x, Sigma_x   a particle's pose and the covariance of its motion since the last draw
//   mu, Sigma    one landmark EKF of that particle
//   z, R         an observation and its covariance; z_hat its prediction
//   H_x, H_m     measurement Jacobians w.r.t. pose and landmark; Q = R + H_m Sigma H_m^T
//   S            predictive covariance H_x Sigma_x H_x^T + Q, K a Kalman gain
#include "core/filter/fastslam2.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/association/associations.h"

namespace rsp::core {

FastSlam2::FastSlam2(const PoseEstimate& initial, std::shared_ptr<const MotionModel> motion_model,
                     const MotionNoiseOptions& noise, const ObservationModel& sensor,
                     const ParticleOptions& particles, double gate_chi2, double grid_cell_m,
                     const CalibrationSetup& calibration)
    : ParticleFilter(std::move(motion_model), noise, sensor, particles, grid_cell_m, calibration),
      gate_chi2_(gate_chi2),
      budget_(particles) {
  const int n = options_.pose_particles;
  particles_.resize(n);
  for (Particle& particle : particles_) {
    particle.pose =
        Pose2::FromVector(initial.pose.vector() + SampleGaussian(initial.covariance, random_));
  }
  if (calibration_.options.odometry) {
    for (Particle& particle : particles_) {
      particle.calibration = SampleCalibrationPrior(calibration_.options, random_);
    }
  }
  log_weights_.assign(n, -std::log(static_cast<double>(n)));
  RefreshPose();
}

void FastSlam2::Predict(const Increment& increment, double dt) {
  const bool calibrating = calibration_.options.odometry;
  for (Particle& particle : particles_) {
    Increment moved_by = increment;
    if (calibrating) {
      WalkCalibration(calibration_.options, dt, random_, &particle.calibration);
      moved_by = Calibrate(increment, dt, particle.calibration, calibration_.turn_bias_per_second);
    }
    const MotionStep step = motion_model_->Apply(particle.pose, moved_by);
    particle.motion_covariance =
        step.J_pose * particle.motion_covariance * step.J_pose.transpose() +
        ProcessNoise(step, moved_by, dt, noise_);
    particle.pose = step.pose;
  }
  RefreshPose();
}

std::vector<FastSlam2::Pairing> FastSlam2::AssociateInParticle(
    const Particle& particle, const std::vector<RangeBearing>& observations,
    const std::vector<Match>& matches) const {
  struct Candidate {
    double distance2;
    int observation;
    int64_t landmark_id;
  };
  std::vector<Candidate> candidates;
  for (const Match& match : matches) {
    const RangeBearing& z = observations[match.observation];
    for (const Match& other : matches) {
      const LandmarkGaussian* landmark =
          particle.map.Find(static_cast<uint64_t>(other.landmark_id));
      if (!landmark) continue;
      Eigen::Matrix<double, 2, 3> H_x;
      Eigen::Matrix2d H_m;
      const Eigen::Vector2d nu =
          Innovation(z, sensor_->Predict(particle.pose, landmark->mean, &H_x, &H_m));
      const Eigen::Matrix2d S = H_x * particle.motion_covariance * H_x.transpose() +
                                H_m * landmark->covariance * H_m.transpose() + z.covariance;
      const double distance2 = nu.dot(S.ldlt().solve(nu));
      if (distance2 <= gate_chi2_)
        candidates.push_back({distance2, match.observation, other.landmark_id});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    return a.distance2 < b.distance2 ||
           (a.distance2 == b.distance2 && a.observation < b.observation);
  });
  std::vector<Pairing> pairings;
  std::unordered_set<int> used_observations;
  std::unordered_set<int64_t> used_landmarks;
  for (const Candidate& candidate : candidates) {
    if (used_observations.count(candidate.observation) ||
        used_landmarks.count(candidate.landmark_id)) {
      continue;
    }
    used_observations.insert(candidate.observation);
    used_landmarks.insert(candidate.landmark_id);
    pairings.push_back({candidate.observation, candidate.landmark_id});
  }
  return pairings;
}

double FastSlam2::ProposeAndWeigh(Particle* particle, const std::vector<RangeBearing>& observations,
                                  const std::vector<Pairing>& pairings) {
  // The proposal: the motion Gaussian corrected by each paired observation in turn; the weight
  // is the product of the sequential predictive likelihoods, i.e. p(z | x_{t-1}, map).
  Eigen::Vector3d x = particle->pose.vector();
  Eigen::Matrix3d Sigma_x = particle->motion_covariance;
  double log_weight = 0.0;
  for (const Pairing& pairing : pairings) {
    const RangeBearing& z = observations[pairing.observation];
    const LandmarkGaussian& landmark =
        *particle->map.Find(static_cast<uint64_t>(pairing.landmark_id));
    Eigen::Matrix<double, 2, 3> H_x;
    Eigen::Matrix2d H_m;
    const Eigen::Vector2d nu =
        Innovation(z, sensor_->Predict(Pose2::FromVector(x), landmark.mean, &H_x, &H_m));
    const Eigen::Matrix2d Q = z.covariance + H_m * landmark.covariance * H_m.transpose();
    const Eigen::Matrix2d S = H_x * Sigma_x * H_x.transpose() + Q;
    const Eigen::Matrix2d S_inverse = S.inverse();
    log_weight += LogGaussian2(nu, S_inverse, std::log(S.determinant()));
    const Eigen::Matrix<double, 3, 2> K = Sigma_x * H_x.transpose() * S_inverse;
    x += K * nu;
    x.z() = WrapAngle(x.z());
    Sigma_x -= K * S * K.transpose();
    Sigma_x = 0.5 * (Sigma_x + Sigma_x.transpose());
  }
  particle->pose = Pose2::FromVector(x + SampleGaussian(Sigma_x, random_));
  particle->motion_covariance.setZero();

  // The particle's landmark EKFs, updated from the drawn pose (a 2x2 update each).
  for (const Pairing& pairing : pairings) {
    const RangeBearing& z = observations[pairing.observation];
    LandmarkGaussian& landmark =
        *particle->map.FindMutable(static_cast<uint64_t>(pairing.landmark_id));
    Eigen::Matrix2d H_m;
    const Eigen::Vector2d nu =
        Innovation(z, sensor_->Predict(particle->pose, landmark.mean, nullptr, &H_m));
    const Eigen::Matrix2d S = H_m * landmark.covariance * H_m.transpose() + z.covariance;
    const Eigen::Matrix2d K = landmark.covariance * H_m.transpose() * S.inverse();
    landmark.mean += K * nu;
    landmark.covariance -= K * S * K.transpose();
    landmark.covariance = 0.5 * (landmark.covariance + landmark.covariance.transpose());
  }
  return log_weight;
}

Status FastSlam2::Update(const std::vector<RangeBearing>& observations,
                         const std::vector<Match>& matches) {
  RSP_RETURN_IF_ERROR(
      CheckMatches(observations, matches, [&](int64_t id) { return catalog_.Contains(id); }));
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(particles_.size());
  for (int i = 0; i < n; ++i) {
    Particle& particle = particles_[i];
    const std::vector<Pairing> pairings = AssociateInParticle(particle, observations, matches);
    // A match this particle cannot pair within the gate is, for it, an outlier: it weighs as an
    // observation at the gate's edge, so such particles lose weight but are not wiped out.
    std::unordered_set<int> paired;
    for (const Pairing& pairing : pairings) paired.insert(pairing.observation);
    for (const Match& match : matches) {
      if (paired.count(match.observation)) continue;
      const Eigen::Matrix2d& R = observations[match.observation].covariance;
      log_weights_[i] += -0.5 * (gate_chi2_ + std::log(R.determinant())) - kLog2Pi;
    }
    log_weights_[i] += ProposeAndWeigh(&particle, observations, pairings);
  }
  NormalizeLogWeights(&log_weights_);
  if (!matches.empty()) budget_.RecordSince(n, start);
  // Resample when the weights degenerate, or to the count the time budget now allows.
  if (EffectiveSampleSize(log_weights_) < options_.resample_ess_fraction * n ||
      budget_.Resizes(n)) {
    const int count = budget_.Count(n);
    // Copying a particle copies its map's root: O(1), the trees stay shared.
    const std::vector<int> parents = SystematicResample(log_weights_, random_, count);
    std::vector<Particle> resampled;
    resampled.reserve(count);
    for (const int parent : parents) resampled.push_back(particles_[parent]);
    particles_.swap(resampled);
    if (calibration_.options.odometry) {
      std::vector<Calibration> calibrations;
      for (const Particle& particle : particles_) calibrations.push_back(particle.calibration);
      RejuvenateCalibrations(&calibrations, random_);
      for (int i = 0; i < count; ++i) particles_[i].calibration = calibrations[i];
    }
    log_weights_.assign(count, -std::log(static_cast<double>(count)));
  }
  for (const Match& match : matches) {
    RefreshMoments(match.landmark_id);
    catalog_.CountSighting(match.landmark_id);
  }
  RefreshPose();
  return Status::Ok();
}

int64_t FastSlam2::AddLandmark(const RangeBearing& observation) {
  std::vector<LandmarkGaussian> initial(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) {
    Eigen::Matrix<double, 2, 3> G_r;
    Eigen::Matrix2d G_z;
    const Particle& particle = particles_[i];
    initial[i].mean =
        sensor_->Invert(particle.pose, {observation.range, observation.bearing}, &G_r, &G_z);
    initial[i].covariance = G_z * observation.covariance * G_z.transpose() +
                            G_r * particle.motion_covariance * G_r.transpose();
  }
  const int64_t id = catalog_.Add(observation.known_id, {initial[0].mean, initial[0].covariance});
  for (size_t i = 0; i < particles_.size(); ++i) {
    particles_[i].map.Set(static_cast<uint64_t>(id), initial[i]);
  }
  RefreshMoments(id);
  return id;
}

Status FastSlam2::SeedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  if (catalog_.size() > 0) {
    return Status::FailedPrecondition("FastSLAM 2.0 already maps landmarks");
  }
  RSP_RETURN_IF_ERROR(ValidateSavedLandmarks(landmarks));
  if (particles_.empty()) return Status::Ok();
  for (const LandmarkEstimate& landmark : landmarks) {
    catalog_.Insert(landmark, {landmark.position, landmark.covariance});
    particles_[0].map.Set(static_cast<uint64_t>(landmark.id),
                          {landmark.position, landmark.covariance});
  }
  // Every particle starts from the same map: one shared tree (copy-on-write).
  for (Particle& particle : particles_) particle.map = particles_[0].map;
  return Status::Ok();
}

void FastSlam2::RemoveLandmark(int64_t landmark_id) {
  if (!catalog_.Contains(landmark_id)) return;
  for (Particle& particle : particles_) particle.map.Erase(static_cast<uint64_t>(landmark_id));
  catalog_.Remove(landmark_id);
}

void FastSlam2::RefreshMoments(int64_t landmark_id) {
  PointMoments moments;
  for (size_t i = 0; i < particles_.size(); ++i) {
    moments.mean += std::exp(log_weights_[i]) *
                    particles_[i].map.Find(static_cast<uint64_t>(landmark_id))->mean;
  }
  for (size_t i = 0; i < particles_.size(); ++i) {
    const LandmarkGaussian& landmark = *particles_[i].map.Find(static_cast<uint64_t>(landmark_id));
    const Eigen::Vector2d d = landmark.mean - moments.mean;
    moments.covariance += std::exp(log_weights_[i]) * (landmark.covariance + d * d.transpose());
  }
  catalog_.SetMoments(landmark_id, moments);
}

void FastSlam2::RefreshPose() {
  std::vector<Pose2> poses(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) poses[i] = particles_[i].pose;
  pose_ = WeightedPoseMoments(poses, log_weights_);
  for (size_t i = 0; i < particles_.size(); ++i) {
    pose_.covariance += std::exp(log_weights_[i]) * particles_[i].motion_covariance;
  }
}

size_t FastSlam2::memory_bytes() const {
  // Tree nodes shared between particles count once; a leaf holds 16 landmark Gaussians.
  return distinct_map_nodes() * (16 * sizeof(LandmarkGaussian) + 64) +
         particles_.size() * sizeof(Particle) + static_cast<size_t>(catalog_.size()) * 160;
}

std::optional<double> FastSlam2::effective_sample_size() const {
  return EffectiveSampleSize(log_weights_);
}

size_t FastSlam2::distinct_map_nodes() const {
  std::unordered_set<const void*> seen;
  for (const Particle& particle : particles_) particle.map.CollectNodes(&seen);
  return seen.size();
}

bool FastSlam2::SaveState(StateWriter* out) const {
  SaveCatalog(out);
  out->PutEngine(random_);
  out->PutVector(log_weights_);
  out->Put<uint64_t>(particles_.size());
  for (const Particle& particle : particles_) {
    out->Put(particle.pose);
    out->PutMatrix(particle.motion_covariance);
    if (calibration_.options.odometry) PutCalibration(particle.calibration, out);
    out->Put<uint64_t>(particle.map.size());
    particle.map.ForEach([&](uint64_t key, const LandmarkGaussian& landmark) {
      out->Put(key);
      out->PutMatrix(landmark.mean);
      out->PutMatrix(landmark.covariance);
    });
  }
  out->Put(budget_.cost_per_particle_ms());  // Layout 6.
  return true;
}

Status FastSlam2::LoadState(StateReader* in) {
  uint64_t count = 0;
  if (!LoadCatalog(in) || !in->GetEngine(&random_) || !in->GetVector(&log_weights_) ||
      !in->GetCount(&count, 3 * sizeof(double)) || count != log_weights_.size() || count == 0 ||
      count > static_cast<uint64_t>(options_.pose_particles)) {
    return in->Error("FastSLAM 2.0 particles");
  }
  particles_.assign(count, Particle{});
  for (Particle& particle : particles_) {
    uint64_t landmarks = 0;
    if (!in->Get(&particle.pose) || !in->GetMatrix(&particle.motion_covariance) ||
        (calibration_.options.odometry && !GetCalibration(in, &particle.calibration)) ||
        !in->GetCount(&landmarks, sizeof(uint64_t))) {
      return in->Error("FastSLAM 2.0 particle");
    }
    for (uint64_t k = 0; k < landmarks; ++k) {
      uint64_t key = 0;
      LandmarkGaussian landmark;
      Eigen::Vector2d mean;
      Eigen::Matrix2d covariance;
      if (!in->Get(&key) || !in->GetMatrix(&mean) || !in->GetMatrix(&covariance) ||
          key > (uint64_t{1} << 40)) {
        return in->Error("FastSLAM 2.0 particle map");
      }
      landmark.mean = mean;
      landmark.covariance = covariance;
      particle.map.Set(key, landmark);
    }
  }
  double cost = 0.0;
  if (in->layout() >= 6 && !in->Get(&cost)) return in->Error("FastSLAM 2.0 time budget");
  budget_.set_cost_per_particle_ms(cost);
  return Status::Ok();
}

std::optional<CalibrationEstimate> FastSlam2::calibration() const {
  if (!calibration_.options.odometry) return std::nullopt;
  std::vector<Calibration> calibrations(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) calibrations[i] = particles_[i].calibration;
  return WeightedCalibration(calibrations, log_weights_);
}

bool FastSlam2::InflatePoseCovariance(const Eigen::Matrix3d& added) {
  for (Particle& particle : particles_) {
    particle.pose = Pose2::FromVector(particle.pose.vector() + SampleGaussian(added, random_));
  }
  RefreshPose();
  return true;
}

}  // namespace rsp::core
