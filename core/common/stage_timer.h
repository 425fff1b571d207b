#ifndef RSP_CORE_COMMON_STAGE_TIMER_H_
#define RSP_CORE_COMMON_STAGE_TIMER_H_

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>

namespace rsp::core {

// Upper bounds of the stage-time histogram's buckets, milliseconds; one more bucket holds the rest.
constexpr std::array<double, 10> kStageHistogramUpperMs = {0.01, 0.03, 0.1,  0.3,   1.0,
                                                           3.0,  10.0, 30.0, 100.0, 300.0};

// Running statistics of one pipeline stage's wall-clock time.
struct StageTime {
  int64_t count = 0;
  double total_s = 0.0;
  double max_s = 0.0;
  double last_s = 0.0;
  std::array<int64_t, kStageHistogramUpperMs.size() + 1> histogram = {};

  void Add(double seconds) {
    ++count;
    total_s += seconds;
    max_s = std::max(max_s, seconds);
    last_s = seconds;
    const auto bucket = std::lower_bound(kStageHistogramUpperMs.begin(),
                                         kStageHistogramUpperMs.end(), seconds * 1e3);
    ++histogram[bucket - kStageHistogramUpperMs.begin()];
  }
  double mean_s() const { return count > 0 ? total_s / static_cast<double>(count) : 0.0; }
  // Another timer's samples joined to these (last_s stays this one's).
  void Merge(const StageTime& other) {
    count += other.count;
    total_s += other.total_s;
    max_s = std::max(max_s, other.max_s);
    for (size_t k = 0; k < histogram.size(); ++k) histogram[k] += other.histogram[k];
  }
};

// Per-stage timing of the pipeline, in the order the paper draws the stages.
struct StageTimes {
  StageTime extraction;
  StageTime prediction;
  StageTime association;
  StageTime update;
  StageTime maintenance;

  void Merge(const StageTimes& other) {
    extraction.Merge(other.extraction);
    prediction.Merge(other.prediction);
    association.Merge(other.association);
    update.Merge(other.update);
    maintenance.Merge(other.maintenance);
  }
};

// Adds the time from construction to destruction to a StageTime.
class ScopedStageTimer {
 public:
  explicit ScopedStageTimer(StageTime* stage)
      : stage_(stage), start_(std::chrono::steady_clock::now()) {}
  ~ScopedStageTimer() {
    stage_->Add(std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  }
  ScopedStageTimer(const ScopedStageTimer&) = delete;
  ScopedStageTimer& operator=(const ScopedStageTimer&) = delete;

 private:
  StageTime* stage_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_STAGE_TIMER_H_
