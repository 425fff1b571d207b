#include "core/map/map_maintenance.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "core/common/validate.h"

namespace rsp::core {

Status MapMaintenanceOptions::Validate() const {
  RSP_RETURN_IF_ERROR(
      CheckCount(promote_after_sightings, 1, 100000, "maintenance.promote_after_sightings"));
  RSP_RETURN_IF_ERROR(CheckCount(drop_tentative_after_misses, 1, 100000,
                                 "maintenance.drop_tentative_after_misses"));
  RSP_RETURN_IF_ERROR(CheckCount(drop_confirmed_after_misses, 0, 100000000,
                                 "maintenance.drop_confirmed_after_misses"));
  RSP_RETURN_IF_ERROR(CheckCount(max_landmarks, 1, kMaxLandmarks, "maintenance.max_landmarks"));
  RSP_RETURN_IF_ERROR(CheckPositive(tentative_gate_m, "maintenance.tentative_gate_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(view_margin_m, "maintenance.view_margin_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(view_margin_rad, "maintenance.view_margin_rad"));
  return doubles.Validate();
}

MapMaintenance::MapMaintenance(const MapMaintenanceOptions& options, const LaserOptions& laser,
                               const ObservationModel& sensor)
    : options_(options), laser_(laser), sensor_(sensor.Clone()), doubles_(options.doubles) {}

bool MapMaintenance::InView(const Eigen::Vector2d& z) const {
  return z.x() > laser_.min_range_m + options_.view_margin_m &&
         z.x() < laser_.max_range_m - options_.view_margin_m &&
         std::abs(z.y()) < 0.5 * laser_.field_of_view_rad - options_.view_margin_rad;
}

void MapMaintenance::CountConfirmedMisses(const Association& association, SlamFilter* filter) {
  std::unordered_set<int64_t> seen;
  for (const auto& match : association.matches) {
    seen.insert(match.landmark_id);
    confirmed_misses_.erase(match.landmark_id);
  }
  std::vector<DoubleLandmarks::InView> in_view;
  for (const int64_t id : filter->LandmarksNearSensor(laser_.max_range_m)) {
    const Eigen::Vector2d z = filter->PredictObservation(id).z_hat;
    if (!InView(z)) continue;
    const std::optional<LandmarkEstimate> landmark = filter->landmark(id);
    in_view.push_back({id, z, seen.count(id) > 0, landmark ? landmark->known_id : kNoKnownId});
  }
  doubles_.Observe(in_view);
  if (options_.merge_doubles && filter->merges_landmarks()) MergeDoubles(filter);
  if (options_.drop_confirmed_after_misses == 0) return;
  for (const auto& landmark : in_view) {
    if (landmark.seen) continue;
    if (++confirmed_misses_[landmark.id] >= options_.drop_confirmed_after_misses) {
      filter->RemoveLandmark(landmark.id);
      doubles_.Forget(landmark.id);
      confirmed_misses_.erase(landmark.id);
      ++counts_.dropped_confirmed;
    }
  }
}

void MapMaintenance::MergeDoubles(SlamFilter* filter) {
  for (const auto& [keep, drop] : doubles_.MergeCandidates()) {
    if (!filter->landmark(keep) || !filter->landmark(drop)) continue;  // Merged this scan.
    const Eigen::Vector2d before = filter->pose().pose.translation();
    const Status status = filter->MergeLandmarks(keep, drop);
    if (!status.ok()) {
      doubles_.RefuseMerge({keep, drop});
      ++counts_.merges_refused;
      last_merge_refusal_ = status.message();
      continue;
    }
    Merged(drop, (filter->pose().pose.translation() - before).norm());
  }
}

bool MapMaintenance::Merge(int64_t keep, int64_t drop, SlamFilter* filter, bool fuse) {
  if (!filter->landmark(keep) || !filter->landmark(drop)) return false;  // Merged already.
  const Eigen::Vector2d before = filter->pose().pose.translation();
  if (fuse && filter->merges_landmarks()) {
    if (!filter->MergeLandmarks(keep, drop).ok()) return false;
  } else {
    filter->RemoveLandmark(drop);  // Its sightings are lost with it.
  }
  Merged(drop, (filter->pose().pose.translation() - before).norm());
  return true;
}

void MapMaintenance::Merged(int64_t drop, double correction_m) {
  doubles_.Forget(drop);
  confirmed_misses_.erase(drop);
  ++counts_.merged;
  counts_.largest_merge_correction_m = std::max(counts_.largest_merge_correction_m, correction_m);
}

MapMaintenance::Tentative* MapMaintenance::FindTentative(const RangeBearing& observation,
                                                         const Eigen::Vector2d& position) {
  Tentative* best = nullptr;
  double best_distance = options_.tentative_gate_m;
  for (auto& candidate : tentative_) {
    if (observation.known_id != kNoKnownId) {
      if (candidate.known_id != observation.known_id) continue;
      // The identity is known, the reading may be an outlier: only sightings that agree count,
      // and one that disagrees starts the count again from itself.
      if ((candidate.position - position).norm() > options_.tentative_gate_m) {
        candidate.position = position;
        candidate.sightings = 0;
      }
      return &candidate;
    }
    const double distance = (candidate.position - position).norm();
    if (distance < best_distance) {
      best_distance = distance;
      best = &candidate;
    }
  }
  return best;
}

void MapMaintenance::Maintain(const std::vector<RangeBearing>& observations,
                              const Association& association, SlamFilter* filter) {
  CountConfirmedMisses(association, filter);

  const PoseEstimate pose = filter->pose();
  std::unordered_set<int64_t> sighted;
  for (const int index : association.unmatched) {
    const RangeBearing& observation = observations[index];
    Eigen::Matrix<double, 2, 3> G_r;
    Eigen::Matrix2d G_z;
    const Eigen::Vector2d position =
        sensor_->Invert(pose.pose, {observation.range, observation.bearing}, &G_r, &G_z);
    const Eigen::Matrix2d covariance =
        G_r * pose.covariance * G_r.transpose() + G_z * observation.covariance * G_z.transpose();
    Tentative* candidate = FindTentative(observation, position);
    if (candidate == nullptr && static_cast<int>(tentative_.size()) >= options_.max_landmarks) {
      ++counts_.refused_at_cap;
      continue;
    }
    if (candidate == nullptr) {
      tentative_.push_back(
          {next_tentative_id_--, observation.known_id, position, covariance, 0, 0});
      candidate = &tentative_.back();
    }
    if (!sighted.insert(candidate->id).second) continue;  // Seen twice in one scan: not evidence.
    ++candidate->sightings;
    candidate->misses = 0;
    // Running mean of the sightings; the filter re-initialises properly on promotion.
    candidate->position += (position - candidate->position) / candidate->sightings;
    candidate->covariance = covariance;
    if (candidate->sightings >= options_.promote_after_sightings) {
      if (filter->landmark_count() < options_.max_landmarks) {
        filter->AddLandmark(observation);
        ++counts_.promoted;
      } else {
        ++counts_.refused_at_cap;
      }
      candidate->sightings = -1;  // Marks it for removal below.
    }
  }

  auto expired = [&](Tentative& candidate) {
    if (candidate.sightings < 0) return true;
    if (sighted.count(candidate.id)) return false;
    if (!InView(sensor_->Predict(pose.pose, candidate.position, nullptr, nullptr))) return false;
    if (++candidate.misses < options_.drop_tentative_after_misses) return false;
    ++counts_.dropped_tentative;
    return true;
  };
  tentative_.erase(std::remove_if(tentative_.begin(), tentative_.end(), expired), tentative_.end());
}

std::vector<LandmarkEstimate> MapMaintenance::tentative() const {
  std::vector<LandmarkEstimate> out;
  out.reserve(tentative_.size());
  for (const auto& candidate : tentative_) {
    out.push_back({candidate.id, candidate.known_id, candidate.position, candidate.covariance,
                   LandmarkStatus::kTentative, candidate.sightings});
  }
  return out;
}

void MapMaintenance::SaveState(StateWriter* out) const {
  out->Put<uint64_t>(tentative_.size());
  for (const Tentative& tentative : tentative_) {  // In order: FindTentative scans it.
    out->Put(tentative.id);
    out->Put(tentative.known_id);
    out->PutMatrix(tentative.position);
    out->PutMatrix(tentative.covariance);
    out->Put(tentative.sightings);
    out->Put(tentative.misses);
  }
  std::vector<std::pair<int64_t, int>> misses(confirmed_misses_.begin(), confirmed_misses_.end());
  std::sort(misses.begin(), misses.end());
  out->Put<uint64_t>(misses.size());
  for (const auto& [id, count] : misses) {
    out->Put(id);
    out->Put(count);
  }
  out->Put(next_tentative_id_);
  out->Put(counts_.promoted);
  out->Put(counts_.dropped_tentative);
  out->Put(counts_.dropped_confirmed);
  out->Put(counts_.refused_at_cap);
  doubles_.SaveState(out);   // Layout 3.
  out->Put(counts_.merged);  // Layout 4.
  out->Put(counts_.largest_merge_correction_m);
  out->Put(counts_.merges_refused);  // Layout 5.
}

bool MapMaintenance::LoadState(StateReader* in) {
  uint64_t count = 0;
  if (!in->GetCount(&count, 2 * sizeof(int64_t))) return false;
  tentative_.assign(count, {});
  for (Tentative& tentative : tentative_) {
    Eigen::Vector2d position;
    Eigen::Matrix2d covariance;
    if (!in->Get(&tentative.id) || !in->Get(&tentative.known_id) || !in->GetMatrix(&position) ||
        !in->GetMatrix(&covariance) || !in->Get(&tentative.sightings) ||
        !in->Get(&tentative.misses)) {
      return false;
    }
    tentative.position = position;
    tentative.covariance = covariance;
  }
  if (!in->GetCount(&count, sizeof(int64_t) + sizeof(int))) return false;
  confirmed_misses_.clear();
  for (uint64_t k = 0; k < count; ++k) {
    int64_t id = 0;
    int misses = 0;
    if (!in->Get(&id) || !in->Get(&misses)) return false;
    confirmed_misses_[id] = misses;
  }
  if (!in->Get(&next_tentative_id_) || !in->Get(&counts_.promoted) ||
      !in->Get(&counts_.dropped_tentative) || !in->Get(&counts_.dropped_confirmed) ||
      !in->Get(&counts_.refused_at_cap)) {
    return false;
  }
  doubles_ = DoubleLandmarks(options_.doubles);  // An older layout has no evidence yet.
  if (in->layout() < 3) return true;
  if (!doubles_.LoadState(in)) return false;
  if (in->layout() < 4) return true;
  if (!in->Get(&counts_.merged) || !in->Get(&counts_.largest_merge_correction_m)) return false;
  return in->layout() < 5 || in->Get(&counts_.merges_refused);
}

}  // namespace rsp::core
