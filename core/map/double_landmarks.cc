#include "core/map/double_landmarks.h"

#include <cmath>

#include "core/common/validate.h"

namespace rsp::core {

Status DoubleLandmarkOptions::Validate() const {
  RSP_RETURN_IF_ERROR(CheckNonNegative(within_m, "maintenance.double_within_m"));
  RSP_RETURN_IF_ERROR(CheckNonNegative(min_separation_m, "maintenance.min_separation_m"));
  RSP_RETURN_IF_ERROR(
      CheckCount(exclusive_sightings, 1, 1000000, "maintenance.double_exclusive_sightings"));
  RSP_RETURN_IF_ERROR(
      CheckCount(replaced_sightings, 0, 1000000, "maintenance.double_replaced_sightings"));
  return CheckCount(window_scans, 1, 100000, "maintenance.unseen_window_scans");
}

bool DoubleLandmarks::Suspect(const Evidence& evidence) const {
  if (evidence.together > 0) return false;
  const bool alternating = evidence.first_only >= options_.exclusive_sightings &&
                           evidence.second_only >= options_.exclusive_sightings;
  // Ids grow with time: the second is the younger.
  const bool replaced = options_.replaced_sightings > 0 && evidence.first_only == 0 &&
                        evidence.second_only >= options_.replaced_sightings;
  return alternating || replaced;
}

void DoubleLandmarks::Observe(const std::vector<InView>& in_view) {
  const double within2 = options_.within_m * options_.within_m;
  const double crowded2 = options_.min_separation_m * options_.min_separation_m;
  int32_t unseen = 0;
  for (size_t i = 0; i < in_view.size(); ++i) {
    const InView& a = in_view[i];
    unseen += !a.seen;
    for (size_t j = i + 1; j < in_view.size(); ++j) {
      const InView& b = in_view[j];
      // The distance between the two, from their predicted (range, bearing).
      const double d2 = a.z.x() * a.z.x() + b.z.x() * b.z.x() -
                        2.0 * a.z.x() * b.z.x() * std::cos(a.z.y() - b.z.y());
      const bool lower_first = a.id < b.id;
      const auto key = lower_first ? std::make_pair(a.id, b.id) : std::make_pair(b.id, a.id);
      if (d2 < crowded2) {
        crowded_.insert(key);
      } else {
        crowded_.erase(key);
      }
      if (a.known_id != kNoKnownId && b.known_id != kNoKnownId && a.known_id != b.known_id) {
        continue;  // Two named objects: what one was seen for says nothing of a double.
      }
      if (!a.seen && !b.seen) continue;  // Nothing learnt about this pair.
      if (d2 > within2) {
        pairs_.erase(key);  // Moved apart: the evidence was about another geometry.
        continue;
      }
      Evidence& evidence = pairs_[key];
      if (a.seen && b.seen) {
        ++evidence.together;
      } else if (a.seen == lower_first) {
        ++evidence.first_only;
      } else {
        ++evidence.second_only;
      }
    }
  }
  window_.emplace_back(static_cast<int32_t>(in_view.size()), unseen);
  while (static_cast<int>(window_.size()) > options_.window_scans) window_.pop_front();
  Summarize();
}

void DoubleLandmarks::Summarize() {
  int64_t predicted = 0, missed = 0;
  for (const auto& [count, not_seen] : window_) {
    predicted += count;
    missed += not_seen;
  }
  health_.predicted_in_view = predicted;
  health_.unseen_share = predicted > 0 ? static_cast<double>(missed) / predicted : 0.0;
  health_.watched_pairs = static_cast<int64_t>(pairs_.size());
  health_.crowded_pairs = static_cast<int>(crowded_.size());
  health_.min_separation_m = options_.min_separation_m;
  health_.suspected_doubles = 0;
  for (const auto& [key, evidence] : pairs_) health_.suspected_doubles += Suspect(evidence);
}

void DoubleLandmarks::Forget(int64_t id) {
  for (auto it = pairs_.begin(); it != pairs_.end();) {
    it = it->first.first == id || it->first.second == id ? pairs_.erase(it) : std::next(it);
  }
  for (auto it = crowded_.begin(); it != crowded_.end();) {
    it = it->first == id || it->second == id ? crowded_.erase(it) : std::next(it);
  }
  Summarize();
}

std::vector<std::pair<int64_t, int64_t>> DoubleLandmarks::Suspects() const {
  std::vector<std::pair<int64_t, int64_t>> suspects;
  for (const auto& [key, evidence] : pairs_) {
    if (Suspect(evidence)) suspects.push_back(key);
  }
  return suspects;
}

std::vector<std::pair<int64_t, int64_t>> DoubleLandmarks::MergeCandidates() const {
  std::vector<std::pair<int64_t, int64_t>> candidates;
  for (const auto& [key, evidence] : pairs_) {
    if (Suspect(evidence) &&
        evidence.first_only + evidence.second_only >= 2 * evidence.refused_at) {
      candidates.push_back(key);
    }
  }
  return candidates;
}

void DoubleLandmarks::RefuseMerge(const std::pair<int64_t, int64_t>& pair) {
  const auto it = pairs_.find(pair);
  if (it != pairs_.end()) it->second.refused_at = it->second.first_only + it->second.second_only;
}

void DoubleLandmarks::SaveState(StateWriter* out) const {
  out->Put<uint64_t>(pairs_.size());
  for (const auto& [key, evidence] : pairs_) {
    out->Put(key.first);
    out->Put(key.second);
    out->Put(evidence.together);
    out->Put(evidence.first_only);
    out->Put(evidence.second_only);
    out->Put(evidence.refused_at);  // Layout 5.
  }
  out->Put<uint64_t>(window_.size());
  for (const auto& [count, unseen] : window_) {
    out->Put(count);
    out->Put(unseen);
  }
  out->Put<uint64_t>(crowded_.size());  // Layout 5.
  for (const auto& [first, second] : crowded_) {
    out->Put(first);
    out->Put(second);
  }
}

bool DoubleLandmarks::LoadState(StateReader* in) {
  uint64_t pairs = 0, scans = 0;
  if (!in->GetCount(&pairs, 28)) return false;
  pairs_.clear();
  for (uint64_t k = 0; k < pairs; ++k) {
    std::pair<int64_t, int64_t> key;
    Evidence evidence;
    if (!in->Get(&key.first) || !in->Get(&key.second) || !in->Get(&evidence.together) ||
        !in->Get(&evidence.first_only) || !in->Get(&evidence.second_only) ||
        (in->layout() >= 5 && !in->Get(&evidence.refused_at))) {
      return false;
    }
    pairs_[key] = evidence;
  }
  if (!in->GetCount(&scans, 8)) return false;
  window_.assign(scans, {});
  for (auto& [count, unseen] : window_) {
    if (!in->Get(&count) || !in->Get(&unseen)) return false;
  }
  crowded_.clear();
  if (in->layout() >= 5) {
    uint64_t crowded = 0;
    if (!in->GetCount(&crowded, 16)) return false;
    for (uint64_t k = 0; k < crowded; ++k) {
      std::pair<int64_t, int64_t> key;
      if (!in->Get(&key.first) || !in->Get(&key.second)) return false;
      crowded_.insert(key);
    }
  }
  Summarize();  // The health follows from the evidence: not saved.
  return true;
}

}  // namespace rsp::core
