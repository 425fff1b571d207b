#include "server/session/worker_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

namespace rsp::server {
namespace {

using Turn = WorkerPool::Turn;

// A task with `units` of work, one a turn; it records its turns in a shared log and fails the
// test if two workers ever run it at once.
class CountingTask : public WorkerPool::Task {
 public:
  CountingTask(int id, std::vector<int>* log, std::mutex* log_mutex)
      : id_(id), log_(log), log_mutex_(log_mutex) {}

  void Add(int units) { units_ += units; }
  void HoldFirstTurnUntil(const std::atomic<bool>* gate) { gate_ = gate; }
  void Finish() { finishing_ = true; }
  int done() const { return done_; }

  Turn RunTurn() override {
    EXPECT_FALSE(inside_.exchange(true)) << "task " << id_ << " on two workers at once";
    EXPECT_FALSE(ended_) << "task " << id_ << " ran after its last turn";
    while (gate_ && !gate_->load()) std::this_thread::yield();
    {
      std::lock_guard<std::mutex> lock(*log_mutex_);
      log_->push_back(id_);
    }
    Turn turn;
    if (units_ > 0) {
      --units_;
      ++done_;
    }
    if (finishing_ && units_ == 0) {
      turn.kind = Turn::Kind::kDone;
      ended_ = true;
    } else if (units_ > 0) {
      turn.kind = Turn::Kind::kMore;
    }
    inside_ = false;
    return turn;
  }

 private:
  const int id_;
  std::vector<int>* log_;
  std::mutex* log_mutex_;
  std::atomic<int> units_{0};
  std::atomic<bool> finishing_{false};
  std::atomic<bool> inside_{false};
  const std::atomic<bool>* gate_ = nullptr;
  int done_ = 0;        // Its own worker's (one at a time).
  bool ended_ = false;  // Likewise: it returned kDone.
};

// Many producers schedule many tasks at once on two workers: every unit of work is done, no task
// ever runs on two workers at once, each ends (WaitDone) once finished, and a done task scheduled
// again never runs (the pool's destructor would run what it still held).
TEST(WorkerPoolTest, EveryTaskRunsOnOneWorkerAtATimeAndEveryUnitIsDone) {
  std::vector<int> log;
  std::mutex log_mutex;
  constexpr int kTasks = 40, kProducers = 4, kUnits = 50;
  std::vector<std::unique_ptr<CountingTask>> tasks;  // Outlive the pool.
  for (int t = 0; t < kTasks; ++t)
    tasks.push_back(std::make_unique<CountingTask>(t, &log, &log_mutex));
  size_t turns = 0;
  {
    WorkerPool pool(2);
    std::vector<std::thread> producers;
    for (int p = 0; p < kProducers; ++p) {
      producers.emplace_back([&, p] {
        for (int u = 0; u < kUnits; ++u) {
          for (int t = p; t < kTasks; t += kProducers) {
            tasks[t]->Add(1);
            pool.Schedule(tasks[t].get());
          }
        }
      });
    }
    for (auto& producer : producers) producer.join();
    for (auto& task : tasks) {
      task->Finish();
      pool.Schedule(task.get());
    }
    for (auto& task : tasks) {
      pool.WaitDone(task.get());
      EXPECT_EQ(task->done(), kUnits);
    }
    {
      std::lock_guard<std::mutex> lock(log_mutex);
      turns = log.size();
    }
    for (auto& task : tasks) pool.Schedule(task.get());
  }
  EXPECT_EQ(log.size(), turns);  // No done task ran again.
}

// The scheduling rule on one worker: between two turns of one task, every other task that had
// work throughout got its turn (first in, first out; a task with more goes to the back), so a
// task with long turns delays the others by at most one of them.
TEST(WorkerPoolTest, BetweenTwoTurnsOfATaskEveryOtherTaskWithWorkHasOne) {
  std::vector<int> log;
  std::mutex log_mutex;
  constexpr int kTasks = 6, kUnits = 20;
  std::vector<std::unique_ptr<CountingTask>> tasks;
  for (int t = 0; t < kTasks; ++t) {
    tasks.push_back(std::make_unique<CountingTask>(t, &log, &log_mutex));
    tasks.back()->Add(kUnits);
    tasks.back()->Finish();
  }
  std::atomic<bool> all_scheduled{false};
  tasks[0]->HoldFirstTurnUntil(&all_scheduled);  // The others queue up behind its first turn.
  {
    WorkerPool pool(1);
    for (auto& task : tasks) pool.Schedule(task.get());
    all_scheduled = true;
    for (auto& task : tasks) pool.WaitDone(task.get());
  }
  ASSERT_EQ(log.size(), static_cast<size_t>(kTasks * kUnits));
  // Round robin: turn k is task k mod kTasks.
  for (size_t k = 0; k < log.size(); ++k) {
    ASSERT_EQ(log[k], static_cast<int>(k % kTasks)) << "turn " << k;
  }
}

// A wake-up asked for by a turn (kAt) comes by itself, once, when due.
TEST(WorkerPoolTest, AWakeUpAskedForComesWhenDue) {
  class Timed : public WorkerPool::Task {
   public:
    Turn RunTurn() override {
      ++turns;
      if (turns == 1)
        return {Turn::Kind::kAt, WorkerPool::Clock::now() + std::chrono::milliseconds(20)};
      return {Turn::Kind::kDone, {}};
    }
    std::atomic<int> turns{0};
  };
  WorkerPool pool(2);
  Timed task;
  const auto start = WorkerPool::Clock::now();
  pool.Schedule(&task);
  pool.WaitDone(&task);
  EXPECT_EQ(task.turns, 2);
  EXPECT_GE(WorkerPool::Clock::now() - start, std::chrono::milliseconds(20));
}

}  // namespace
}  // namespace rsp::server
