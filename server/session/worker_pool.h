#ifndef RSP_SERVER_SESSION_WORKER_POOL_H_
#define RSP_SERVER_SESSION_WORKER_POOL_H_

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

// Sessions run on a fixed set of threads, not a thread each. The scheduling rule: a task with
// work is in the ready queue once, first in first out; a worker takes the first and runs one turn
// of it (what its input queue holds, within a time budget the task keeps, or at least one
// input); a task with more goes to the back. A task is on at most one worker at a time, so its
// inputs stay in order, and no task waits for more than one turn of each task ahead of it. An
// idle task is in no queue and costs no thread and no wake-up; one that asks to be woken at a
// time waits in a timer map until then (or until work comes). Thread-safe.
namespace rsp::server {

class WorkerPool {
 public:
  using Clock = std::chrono::steady_clock;

  // What a turn leaves: nothing to do until Schedule, more to do now, a wake-up due at `at`, or
  // the task's last turn.
  struct Turn {
    enum class Kind { kIdle, kMore, kAt, kDone };
    Kind kind = Kind::kIdle;
    Clock::time_point at;
  };

  class Task {
   public:
    virtual ~Task() = default;
    virtual Turn RunTurn() = 0;

   private:
    friend class WorkerPool;
    // Under the pool's mutex.
    bool queued_ = false;   // In the ready queue.
    bool running_ = false;  // On a worker now.
    bool again_ = false;    // Scheduled while running: queued once its turn ends.
    bool done_ = false;     // Its last turn ran.
    // Its one pending wake-up in the pool's timers_, if any.
    std::multimap<Clock::time_point, Task*>::iterator timer_;
    bool timed_ = false;
  };

  explicit WorkerPool(int threads);  // 0: the machine's cores.
  ~WorkerPool();                     // Every task must be done (or never scheduled).

  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // The task has work: it gets a turn soon. No effect on a done task.
  void Schedule(Task* task);
  // Returns once the task's last turn (kDone) has ended, forgetting its wake-ups: no worker
  // touches it after. Not from one of the pool's own threads.
  void WaitDone(Task* task);

  int threads() const { return static_cast<int>(threads_.size()); }

  // The process's shared pool (the machine's cores), for sessions given none.
  static std::shared_ptr<WorkerPool> Default();

 private:
  void Work();
  void Queue(Task* task);  // Requires mutex_.

  std::mutex mutex_;  // Guards everything below and the tasks' scheduling fields.
  std::condition_variable changed_;
  std::condition_variable done_;
  std::deque<Task*> ready_;
  std::multimap<Clock::time_point, Task*> timers_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;  // Last: they start after the members they use.
};

}  // namespace rsp::server

#endif  // RSP_SERVER_SESSION_WORKER_POOL_H_
