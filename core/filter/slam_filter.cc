#include "core/filter/slam_filter.h"

#include <algorithm>
#include <string>
#include <unordered_set>

namespace rsp::core {

Status SlamFilter::SeedLandmarks(const std::vector<LandmarkEstimate>&) {
  return Status::FailedPrecondition("this filter cannot start from a saved map");
}

Status SlamFilter::ResetPose(const PoseEstimate&) {
  return Status::FailedPrecondition("this filter's map is correlated with its pose: cannot reset");
}

Status ValidateSavedLandmarks(const std::vector<LandmarkEstimate>& landmarks) {
  std::unordered_set<int64_t> ids, known_ids;
  for (const LandmarkEstimate& landmark : landmarks) {
    const std::string which = "saved landmark " + std::to_string(landmark.id);
    if (landmark.id <= 0 || !ids.insert(landmark.id).second) {
      return Status::InvalidArgument(which + ": ids must be positive and unique");
    }
    if (landmark.known_id != kNoKnownId && !known_ids.insert(landmark.known_id).second) {
      return Status::InvalidArgument(which + ": known id " + std::to_string(landmark.known_id) +
                                     " is already another landmark's");
    }
    const Eigen::Matrix2d& c = landmark.covariance;
    if (!landmark.position.allFinite() || !c.allFinite()) {
      return Status::InvalidArgument(which + ": position or covariance is not finite");
    }
    if (c(0, 1) != c(1, 0) || c(0, 0) < 0 || c(1, 1) < 0 ||
        c(0, 0) * c(1, 1) - c(0, 1) * c(1, 0) < 0) {
      return Status::InvalidArgument(which +
                                     ": covariance is not symmetric positive semi-definite");
    }
    if (landmark.sightings < 0) return Status::InvalidArgument(which + ": negative sightings");
  }
  return Status::Ok();
}

Status CheckMatches(const std::vector<RangeBearing>& observations,
                    const std::vector<Match>& matches, const std::function<bool(int64_t)>& mapped) {
  for (const Match& match : matches) {
    if (match.observation < 0 || match.observation >= static_cast<int>(observations.size())) {
      return Status::InvalidArgument("match names observation " +
                                     std::to_string(match.observation) + " of " +
                                     std::to_string(observations.size()));
    }
    if (!mapped(match.landmark_id)) {
      return Status::InvalidArgument("match names landmark " + std::to_string(match.landmark_id) +
                                     ", which is not mapped");
    }
  }
  return Status::Ok();
}

void SaveChanges(const LandmarkChanges& changes, StateWriter* out) {
  out->Put<uint8_t>(changes.all);
  out->PutVector(changes.changed);
  out->PutVector(changes.removed);
}

void SaveIdMap(const std::unordered_map<int64_t, int64_t>& map, StateWriter* out) {
  std::vector<std::pair<int64_t, int64_t>> entries(map.begin(), map.end());
  std::sort(entries.begin(), entries.end());
  out->Put<uint64_t>(entries.size());
  for (const auto& [key, value] : entries) {
    out->Put(key);
    out->Put(value);
  }
}

bool LoadIdMap(StateReader* in, std::unordered_map<int64_t, int64_t>* map) {
  uint64_t count = 0;
  if (!in->GetCount(&count, 2 * sizeof(int64_t))) return false;
  map->clear();
  for (uint64_t k = 0; k < count; ++k) {
    int64_t key = 0, value = 0;
    if (!in->Get(&key) || !in->Get(&value)) return false;
    (*map)[key] = value;
  }
  return true;
}

bool LoadChanges(StateReader* in, LandmarkChanges* changes) {
  uint8_t all = 0;
  if (!in->Get(&all) || !in->GetVector(&changes->changed) || !in->GetVector(&changes->removed)) {
    return false;
  }
  changes->all = all != 0;
  return true;
}

}  // namespace rsp::core
