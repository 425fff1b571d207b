#include "server/session/stream_progress.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

namespace rsp::server {
namespace {

using Clock = StreamProgress::Clock;
using Kind = StreamProgress::Step::Kind;
constexpr auto kInterval = std::chrono::milliseconds(20);

InputOutcome Applied(uint64_t sequence) { return {sequence, core::Status::Ok(), false}; }
InputOutcome Rejected(uint64_t sequence) {
  return {sequence, core::Status::InvalidArgument("bad"), false};
}

TEST(StreamProgressTest, TheOpeningAckSaysWhereToResumeAtOnce) {
  StreamProgress progress(kInterval);
  const auto now = Clock::now();
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // Nothing to say before `open`.
  progress.Opened(41);
  const auto step = progress.Next(now, false);
  ASSERT_EQ(step.kind, Kind::kWriteAck);
  EXPECT_EQ(step.applied_sequence, 41u);
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // One ack in flight at a time.
}

TEST(StreamProgressTest, OutcomesWithinAnIntervalShareOneAckAfterTheTimer) {
  StreamProgress progress(kInterval);
  auto now = Clock::now();
  progress.Opened(0);
  ASSERT_EQ(progress.Next(now, false).kind, Kind::kWriteAck);
  progress.WriteDone();
  for (uint64_t k = 1; k <= 3; ++k) progress.Queued();
  progress.Outcome(Applied(1));
  const auto timer = progress.Next(now, false);
  ASSERT_EQ(timer.kind, Kind::kArmTimer);
  EXPECT_EQ(timer.timer_at, now + kInterval);
  progress.Outcome(Rejected(2));
  progress.Outcome(Applied(3));
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // Armed once, not again.
  progress.TimerFired();
  const auto ack = progress.Next(now + std::chrono::milliseconds(1), false);
  ASSERT_EQ(ack.kind, Kind::kWriteAck);
  EXPECT_EQ(ack.applied_sequence, 3u);
  ASSERT_EQ(ack.rejections.size(), 1u);
  EXPECT_EQ(ack.rejections[0].sequence, 2u);
  EXPECT_EQ(progress.outstanding(), 0);
}

TEST(StreamProgressTest, ADrainingStreamAcksAtOnceAndFinishesWhenAllIsAcknowledged) {
  StreamProgress progress(kInterval);
  const auto now = Clock::now();
  progress.Opened(0);
  ASSERT_EQ(progress.Next(now, false).kind, Kind::kWriteAck);
  progress.WriteDone();
  progress.Queued();
  progress.Queued();
  progress.EndReads();
  EXPECT_EQ(progress.phase(), StreamProgress::Phase::kDraining);
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // Two outcomes still due.
  progress.Outcome(Applied(1));
  ASSERT_EQ(progress.Next(now, false).kind, Kind::kWriteAck);  // No coalescing when draining.
  progress.Outcome(Applied(2));
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // The first ack is in flight.
  progress.WriteDone();
  const auto last = progress.Next(now, false);
  ASSERT_EQ(last.kind, Kind::kWriteAck);
  EXPECT_EQ(last.applied_sequence, 2u);
  progress.WriteDone();
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kFinish);
  EXPECT_EQ(progress.Next(now, false).kind, Kind::kNone);  // Finished once.
}

TEST(StreamProgressTest, CancelFinishesWithoutAnAckAndFailureWithoutWaiting) {
  StreamProgress cancelled(kInterval);
  cancelled.Opened(0);
  cancelled.Queued();
  cancelled.Cancel();
  EXPECT_EQ(cancelled.Next(Clock::now(), true).kind, Kind::kFinish);

  StreamProgress writing(kInterval);  // Cancelled with an ack in flight: after it completes.
  writing.Opened(0);
  ASSERT_EQ(writing.Next(Clock::now(), false).kind, Kind::kWriteAck);
  writing.Cancel();
  EXPECT_EQ(writing.Next(Clock::now(), true).kind, Kind::kNone);
  writing.WriteDone();
  EXPECT_EQ(writing.Next(Clock::now(), true).kind, Kind::kFinish);

  StreamProgress failed(kInterval);  // Failed: outstanding outcomes no longer count.
  failed.Opened(0);
  ASSERT_EQ(failed.Next(Clock::now(), false).kind, Kind::kWriteAck);
  failed.WriteDone();
  failed.Queued();
  failed.EndReads();
  failed.DropOutstanding();
  EXPECT_EQ(failed.Next(Clock::now(), true).kind, Kind::kFinish);
}

// The reactor's use of it, with real threads: a worker delivers outcomes, a "gRPC" thread
// completes writes and fires timers, the client ends its reads. Every outcome is acknowledged,
// every rejection reported once, and the stream finishes exactly once (run under TSan).
TEST(StreamProgressTest, ConcurrentOutcomesWritesAndTimersAckEverythingAndFinishOnce) {
  constexpr uint64_t kInputs = 2000;
  std::mutex mutex;  // The reactor's mutex.
  std::condition_variable changed;
  StreamProgress progress(std::chrono::microseconds(200));
  std::deque<Kind> completions;  // Write completions and timer expiries for the "gRPC" thread.
  uint64_t acked = 0;
  size_t rejections = 0;
  int finishes = 0;
  auto advance = [&](std::unique_lock<std::mutex>& lock) {
    const auto step = progress.Next(Clock::now(), false);
    switch (step.kind) {
      case Kind::kWriteAck:
        acked = std::max(acked, step.applied_sequence);
        rejections += step.rejections.size();
        completions.push_back(Kind::kWriteAck);
        break;
      case Kind::kArmTimer:
        completions.push_back(Kind::kArmTimer);
        break;
      case Kind::kFinish:
        ++finishes;
        break;
      case Kind::kNone:
        break;
    }
    lock.unlock();
    changed.notify_all();
  };
  {
    std::unique_lock<std::mutex> lock(mutex);
    progress.Opened(0);
    for (uint64_t k = 0; k < kInputs; ++k) progress.Queued();
    advance(lock);
  }
  std::thread worker([&] {
    for (uint64_t k = 1; k <= kInputs; ++k) {
      std::unique_lock<std::mutex> lock(mutex);
      progress.Outcome(k % 10 == 0 ? Rejected(k) : Applied(k));
      advance(lock);
    }
  });
  std::thread grpc([&] {
    for (;;) {
      std::unique_lock<std::mutex> lock(mutex);
      changed.wait(lock, [&] { return !completions.empty() || finishes > 0; });
      if (completions.empty()) return;
      const Kind completion = completions.front();
      completions.pop_front();
      if (completion == Kind::kArmTimer) {
        lock.unlock();
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        lock.lock();
        progress.TimerFired();
      } else {
        progress.WriteDone();
      }
      advance(lock);
    }
  });
  {
    std::unique_lock<std::mutex> lock(mutex);
    progress.EndReads();  // The client has sent everything.
    advance(lock);
  }
  worker.join();
  grpc.join();
  EXPECT_EQ(finishes, 1);
  EXPECT_EQ(acked, kInputs);
  EXPECT_EQ(rejections, kInputs / 10);
  EXPECT_EQ(progress.phase(), StreamProgress::Phase::kFinished);
}

}  // namespace
}  // namespace rsp::server
