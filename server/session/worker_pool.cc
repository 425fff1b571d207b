#include "server/session/worker_pool.h"

#include <pthread.h>

#include <algorithm>

namespace rsp::server {

WorkerPool::WorkerPool(int threads) {
  const int count =
      threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  for (int k = 0; k < count; ++k) {
    threads_.emplace_back([this] {
      pthread_setname_np(pthread_self(), "rsp-worker");
      Work();
    });
  }
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  for (std::thread& thread : threads_) thread.join();
}

std::shared_ptr<WorkerPool> WorkerPool::Default() {
  // Never destroyed: sessions may outlive static destruction at exit.
  static WorkerPool* pool = new WorkerPool(0);
  return std::shared_ptr<WorkerPool>(pool, [](WorkerPool*) {});
}

void WorkerPool::Queue(Task* task) {
  if (task->done_) return;
  if (task->running_) {
    task->again_ = true;
    return;
  }
  if (task->queued_) return;
  task->queued_ = true;
  ready_.push_back(task);
  changed_.notify_one();
}

void WorkerPool::Schedule(Task* task) {
  std::lock_guard<std::mutex> lock(mutex_);
  Queue(task);
}

void WorkerPool::WaitDone(Task* task) {
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [&] { return task->done_ && !task->running_; });
}

void WorkerPool::Work() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    // Wake-ups that are due join the ready queue.
    const auto now = Clock::now();
    while (!timers_.empty() && timers_.begin()->first <= now) {
      Task* task = timers_.begin()->second;
      timers_.erase(timers_.begin());
      task->timed_ = false;
      Queue(task);
    }
    if (ready_.empty()) {
      if (stopping_) return;
      if (timers_.empty()) {
        changed_.wait(lock);
      } else {
        // A copy: wait_until holds on to its argument, and another worker may erase the timer.
        const Clock::time_point next = timers_.begin()->first;
        changed_.wait_until(lock, next);
      }
      continue;
    }
    Task* task = ready_.front();
    ready_.pop_front();
    task->queued_ = false;
    task->running_ = true;
    lock.unlock();
    const Turn turn = task->RunTurn();
    lock.lock();
    task->running_ = false;
    if (task->timed_) {  // A turn replaces the wake-up it was given before.
      timers_.erase(task->timer_);
      task->timed_ = false;
    }
    switch (turn.kind) {
      case Turn::Kind::kDone:
        task->done_ = true;
        done_.notify_all();
        continue;
      case Turn::Kind::kMore:
        task->again_ = true;
        break;
      case Turn::Kind::kAt:
        task->timer_ = timers_.emplace(turn.at, task);
        task->timed_ = true;
        changed_.notify_one();  // A sleeping worker may have to wake earlier now.
        break;
      case Turn::Kind::kIdle:
        break;
    }
    if (task->again_) {
      task->again_ = false;
      Queue(task);
    }
  }
}

}  // namespace rsp::server
