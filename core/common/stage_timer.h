#ifndef RSP_CORE_COMMON_STAGE_TIMER_H_
#define RSP_CORE_COMMON_STAGE_TIMER_H_

#include <algorithm>
#include <chrono>
#include <cstdint>

namespace rsp::core {

// Running statistics of one pipeline stage's wall-clock time.
struct StageTime {
  int64_t count = 0;
  double total_s = 0.0;
  double max_s = 0.0;
  double last_s = 0.0;

  void Add(double seconds) {
    ++count;
    total_s += seconds;
    max_s = std::max(max_s, seconds);
    last_s = seconds;
  }
  double mean_s() const { return count > 0 ? total_s / static_cast<double>(count) : 0.0; }
};

// Per-stage timing of the pipeline, in the order the paper draws the stages.
struct StageTimes {
  StageTime extraction;
  StageTime prediction;
  StageTime association;
  StageTime update;
  StageTime maintenance;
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
