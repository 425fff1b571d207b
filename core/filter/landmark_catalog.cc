#include "core/filter/landmark_catalog.h"

#include <algorithm>
#include <cassert>

namespace rsp::core {

LandmarkCatalog::LandmarkCatalog(const ObservationModel& sensor, double grid_cell_m)
    : sensor_(sensor.Clone()), grid_(grid_cell_m) {}

int64_t LandmarkCatalog::Add(int64_t known_id, const PointMoments& moments) {
  const int64_t id = next_id_++;
  entries_[id] = {known_id, 1, moments};
  if (known_id != kNoKnownId) id_of_known_id_[known_id] = id;
  grid_.Set(id, moments.mean);
  changes_.changed.push_back(id);
  return id;
}

void LandmarkCatalog::Insert(const LandmarkEstimate& landmark, const PointMoments& moments) {
  entries_[landmark.id] = {landmark.known_id, landmark.sightings, moments};
  if (landmark.known_id != kNoKnownId) id_of_known_id_[landmark.known_id] = landmark.id;
  grid_.Set(landmark.id, moments.mean);
  next_id_ = std::max(next_id_, landmark.id + 1);
  changes_.changed.push_back(landmark.id);
}

void LandmarkCatalog::SetMoments(int64_t id, const PointMoments& moments) {
  auto& entry = entries_.at(id);
  entry.moments = moments;
  grid_.Set(id, moments.mean);
  changes_.changed.push_back(id);
}

void LandmarkCatalog::CountSighting(int64_t id) {
  ++entries_.at(id).sightings;
  changes_.changed.push_back(id);
}

void LandmarkCatalog::Remove(int64_t id) {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return;
  if (it->second.known_id != kNoKnownId) id_of_known_id_.erase(it->second.known_id);
  grid_.Erase(id);
  entries_.erase(it);
  changes_.removed.push_back(id);
}

std::vector<int64_t> LandmarkCatalog::Near(const Pose2& world_T_robot, double radius) const {
  return grid_.Near(world_T_robot.TransformPoint(sensor_->robot_T_sensor().translation()), radius);
}

std::optional<int64_t> LandmarkCatalog::FindByKnownId(int64_t known_id) const {
  const auto it = id_of_known_id_.find(known_id);
  if (it == id_of_known_id_.end()) return std::nullopt;
  return it->second;
}

LandmarkPrediction LandmarkCatalog::Predict(const PoseMoments& pose, int64_t id) const {
  const Entry& entry = entries_.at(id);
  Eigen::Matrix<double, 2, 3> J_z_robot;
  Eigen::Matrix2d J_z_landmark;
  LandmarkPrediction prediction;
  prediction.landmark_id = id;
  prediction.z_hat = sensor_->Predict(pose.mean, entry.moments.mean, &J_z_robot, &J_z_landmark);
  prediction.covariance = J_z_robot * pose.covariance * J_z_robot.transpose() +
                          J_z_landmark * entry.moments.covariance * J_z_landmark.transpose();
  return prediction;
}

std::vector<LandmarkEstimate> LandmarkCatalog::Estimates() const {
  std::vector<LandmarkEstimate> out;
  out.reserve(entries_.size());
  for (const auto& [id, entry] : entries_) {
    out.push_back({id, entry.known_id, entry.moments.mean, entry.moments.covariance,
                   LandmarkStatus::kConfirmed, entry.sightings});
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  return out;
}

std::optional<LandmarkEstimate> LandmarkCatalog::Estimate(int64_t id) const {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return std::nullopt;
  const Entry& entry = it->second;
  return LandmarkEstimate{id,
                          entry.known_id,
                          entry.moments.mean,
                          entry.moments.covariance,
                          LandmarkStatus::kConfirmed,
                          entry.sightings};
}

LandmarkChanges LandmarkCatalog::TakeChanges() {
  LandmarkChanges changes;
  std::swap(changes, changes_);
  auto& changed = changes.changed;
  std::sort(changed.begin(), changed.end());
  changed.erase(std::unique(changed.begin(), changed.end()), changed.end());
  // A landmark added and removed since the last call was never seen: only its removal is.
  changed.erase(std::remove_if(changed.begin(), changed.end(),
                               [&](int64_t id) { return entries_.count(id) == 0; }),
                changed.end());
  return changes;
}

void LandmarkCatalog::SaveState(StateWriter* out) const {
  std::vector<int64_t> ids;
  ids.reserve(entries_.size());
  for (const auto& [id, entry] : entries_) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  out->Put<uint64_t>(ids.size());
  for (const int64_t id : ids) {
    const Entry& entry = entries_.at(id);
    out->Put(id);
    out->Put(entry.known_id);
    out->Put(entry.sightings);
    out->PutMatrix(entry.moments.mean);
    out->PutMatrix(entry.moments.covariance);
  }
  SaveIdMap(id_of_known_id_, out);
  out->Put(next_id_);
  SaveChanges(changes_, out);
}

bool LandmarkCatalog::LoadState(StateReader* in) {
  uint64_t count = 0;
  if (!in->GetCount(&count, 2 * sizeof(int64_t))) return false;
  entries_.clear();
  for (uint64_t k = 0; k < count; ++k) {
    int64_t id = 0;
    Entry entry{};
    if (!in->Get(&id) || !in->Get(&entry.known_id) || !in->Get(&entry.sightings) ||
        !in->GetMatrix(&entry.moments.mean) || !in->GetMatrix(&entry.moments.covariance)) {
      return false;
    }
    grid_.Set(id, entry.moments.mean);  // Near() sorts: the grid's own order never shows.
    entries_[id] = entry;
  }
  return LoadIdMap(in, &id_of_known_id_) && in->Get(&next_id_) && LoadChanges(in, &changes_);
}

}  // namespace rsp::core
