#include "server/storage/group_commit.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace rsp::server {

GroupCommit::GroupCommit(int fd, std::chrono::microseconds interval)
    : fd_(fd), interval_(interval), thread_([this] { Run(); }) {}

GroupCommit::~GroupCommit() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void GroupCommit::Enqueue(std::function<core::Status()> flush,
                          std::function<void(core::Status)> done) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    waiting_.push_back({std::move(flush), std::move(done)});
  }
  changed_.notify_all();
}

void GroupCommit::Run() {
  auto last_start = std::chrono::steady_clock::now() - interval_;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stop_ || !waiting_.empty(); });
    if (waiting_.empty()) return;  // Stopping, nothing waits.
    // At most one round per interval: the waiters of a few milliseconds share one sync.
    if (!stop_) changed_.wait_until(lock, last_start + interval_, [&] { return stop_; });
    last_start = std::chrono::steady_clock::now();
    // What waits now was written before this round starts: the sync covers it.
    std::vector<Waiter> round;
    round.swap(waiting_);
    lock.unlock();
    std::vector<core::Status> flushed(round.size());
    for (size_t k = 0; k < round.size(); ++k) {
      if (round[k].flush) flushed[k] = round[k].flush();
    }
    core::Status status;
    if (::syncfs(fd_) != 0) {
      status = {core::StatusCode::kUnavailable,
                std::string("syncfs of the data directory failed: ") + std::strerror(errno)};
    }
    for (size_t k = 0; k < round.size(); ++k) {
      round[k].done(flushed[k].ok() ? status : flushed[k]);
    }
    lock.lock();
  }
}

}  // namespace rsp::server
