#include "server/session/stream_progress.h"

#include <algorithm>
#include <utility>

namespace rsp::server {

void StreamProgress::Opened(uint64_t resume_sequence) {
  applied_ = resume_sequence;
  dirty_ = true;  // The first ack tells the client where to resume.
  if (phase_ == Phase::kOpening) phase_ = Phase::kStreaming;
}

void StreamProgress::Outcome(const InputOutcome& outcome) {
  --outstanding_;
  applied_ = std::max(applied_, outcome.sequence);
  if (!outcome.status.ok()) rejections_.push_back(outcome);
  if (outcome.skipped_first > 0) skipped_.emplace_back(outcome.skipped_first, outcome.skipped_last);
  dirty_ = true;
}

void StreamProgress::EndReads() {
  if (phase_ == Phase::kOpening || phase_ == Phase::kStreaming) phase_ = Phase::kDraining;
}

void StreamProgress::Cancel() {
  if (phase_ != Phase::kFinished) phase_ = Phase::kCancelled;
}

void StreamProgress::TimerFired() {
  if (timer_ == Timer::kArmed) timer_ = Timer::kFired;
}

StreamProgress::Step StreamProgress::Next(Clock::time_point now, bool failed) {
  Step step;
  if (phase_ == Phase::kFinished || writing_) return step;
  const bool reads_done = phase_ == Phase::kDraining || phase_ == Phase::kCancelled;
  if (dirty_ && phase_ != Phase::kCancelled) {
    if (!reads_done && timer_ != Timer::kFired && now < last_ack_ + interval_) {
      if (timer_ == Timer::kIdle) {
        timer_ = Timer::kArmed;
        step.kind = Step::Kind::kArmTimer;
        step.timer_at = last_ack_ + interval_;
      }
      return step;
    }
    last_ack_ = now;
    if (timer_ == Timer::kFired) timer_ = Timer::kIdle;
    step.kind = Step::Kind::kWriteAck;
    step.applied_sequence = applied_;
    step.rejections = std::move(rejections_);
    rejections_.clear();
    step.skipped = std::move(skipped_);
    skipped_.clear();
    dirty_ = false;
    writing_ = true;
    return step;
  }
  if (reads_done && (outstanding_ <= 0 || failed || phase_ == Phase::kCancelled)) {
    phase_ = Phase::kFinished;
    step.kind = Step::Kind::kFinish;
  }
  return step;
}

}  // namespace rsp::server
