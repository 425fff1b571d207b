#ifndef RSP_SERVER_SESSION_STREAM_PROGRESS_H_
#define RSP_SERVER_SESSION_STREAM_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <utility>
#include <vector>

#include "server/session/session_types.h"

namespace rsp::server {

// One sensor stream's acknowledgement state machine, without gRPC: the stream's phase, the
// inputs whose outcome is still due, the ack being gathered and its coalescing timer. Acks go
// out at most once per `interval` while data flows and at once when the client has finished;
// the stream finishes when nothing is left to say. The gRPC reactor (server/api) calls it under
// its own mutex and does what Next() says after releasing it. Not thread-safe by itself.
class StreamProgress {
 public:
  using Clock = std::chrono::steady_clock;

  // Opening: waiting for `open`. Streaming. Draining: no more reads count (the client closed,
  // or the stream failed); outcomes still due are acknowledged, then it finishes. Cancelled:
  // finishes at once, no ack. Finished.
  enum class Phase { kOpening, kStreaming, kDraining, kCancelled, kFinished };

  // What the caller does next, outside its lock.
  struct Step {
    enum class Kind { kNone, kWriteAck, kArmTimer, kFinish };
    Kind kind = Kind::kNone;
    uint64_t applied_sequence = 0;         // kWriteAck: everything up to here is handled,
    std::vector<InputOutcome> rejections;  // these of them rejected,
    std::vector<std::pair<uint64_t, uint64_t>> skipped;  // and these ranges jumped over.
    Clock::time_point timer_at;                          // kArmTimer: call TimerFired() then.
  };

  explicit StreamProgress(Clock::duration interval) : interval_(interval) {}

  void Opened(uint64_t resume_sequence);  // Acks start from where the client resumes.
  // Inputs (one, or a batch's) were handed to the session.
  void Queued(int64_t inputs = 1) { outstanding_ += inputs; }
  void Outcome(const InputOutcome& outcome);
  void EndReads();  // Opening or streaming -> draining.
  void Cancel();
  void DropOutstanding() { outstanding_ = 0; }  // The stream failed: outcomes no longer count.
  void TimerFired();
  void WriteDone() { writing_ = false; }

  // The next step at `now`; `failed`: the stream has a non-OK finish status (it finishes
  // without waiting for outstanding outcomes). A kWriteAck or kFinish step is taken: the ack
  // is in flight until WriteDone(), and the stream finished.
  Step Next(Clock::time_point now, bool failed);

  Phase phase() const { return phase_; }
  int64_t outstanding() const { return outstanding_; }

 private:
  // The coalescing timer: idle, armed for the end of the interval, fired (write now). An
  // armed timer is never re-armed: it fires first.
  enum class Timer { kIdle, kArmed, kFired };

  const Clock::duration interval_;
  Phase phase_ = Phase::kOpening;
  Timer timer_ = Timer::kIdle;
  bool writing_ = false;
  bool dirty_ = false;  // Something to acknowledge since the last ack.
  int64_t outstanding_ = 0;
  uint64_t applied_ = 0;
  std::vector<InputOutcome> rejections_;
  std::vector<std::pair<uint64_t, uint64_t>> skipped_;
  Clock::time_point last_ack_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_STREAM_PROGRESS_H_
