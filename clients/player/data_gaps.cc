#include "clients/player/data_gaps.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace rsp::clients {

void DataGaps::Add(double timestamp, uint32_t id) {
  if (!has_last_) {
    has_last_ = true;
    last_time_ = timestamp;
    last_id_ = id;
    return;
  }
  const double interval = timestamp - last_time_;
  const bool ids_count = id_steps_ >= kIdStepsTrusted;
  if (ids_count && id > last_id_ + 1) {
    missing_ += id - last_id_ - 1;
    largest_gap_s_ = std::max(largest_gap_s_, interval);
  }
  if (id != 0 && id == last_id_ + 1) {
    ++id_steps_;
  } else if (id != last_id_ + 1 && !ids_count) {
    id_steps_ = 0;
  }
  last_id_ = id;
  last_time_ = timestamp;
  if (!(interval > 0.0)) return;  // A repeated (or backwards) stamp says nothing of the rate.
  recent_.push_back(interval);
  if (recent_.size() > kIntervals) recent_.pop_front();
  if (recent_.size() < kMinIntervals && unjudged_.size() < kMinIntervals) {
    unjudged_.emplace_back(interval, ids_count);  // Judged once the rate is known.
    return;
  }
  for (const auto& [early, by_ids] : unjudged_) Judge(early, by_ids);
  unjudged_.clear();
  Judge(interval, ids_count);
}

void DataGaps::Judge(double interval, bool counted_by_ids) {
  const double period = Period();
  if (!(period > 0.0) || interval <= 1.5 * period) return;
  if (!counted_by_ids) missing_ += static_cast<uint64_t>(std::llround(interval / period)) - 1;
  largest_gap_s_ = std::max(largest_gap_s_, interval);
}

double DataGaps::Period() const {
  // The mean of the recent intervals, gaps left out: those past 1.5 times their lower quartile
  // (gaps may be most of the intervals when a queue keeps overflowing, and an interval of two
  // periods, one message missing, must not raise the mean).
  std::vector<double> sorted(recent_.begin(), recent_.end());
  if (sorted.empty()) return 0.0;
  std::nth_element(sorted.begin(), sorted.begin() + (sorted.size() - 1) / 4, sorted.end());
  const double quartile = sorted[(sorted.size() - 1) / 4];
  double sum = 0.0;
  int count = 0;
  for (const double interval : recent_) {
    if (interval > 1.5 * quartile) continue;
    sum += interval;
    ++count;
  }
  return count > 0 ? sum / count : 0.0;
}

}  // namespace rsp::clients
