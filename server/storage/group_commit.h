#ifndef RSP_SERVER_STORAGE_GROUP_COMMIT_H_
#define RSP_SERVER_STORAGE_GROUP_COMMIT_H_

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "core/common/status.h"

// The group commit of every session's journal (FsyncPolicy::kBatch).
namespace rsp::server {

// Group commit for FsyncPolicy::kBatch: a thread runs one syncfs(2) per round, at most one
// round per interval, whenever something waits, and then answers what waited for that round
// in the order it came.
class GroupCommit {
 public:
  GroupCommit(int fd, std::chrono::microseconds interval);
  ~GroupCommit();  // Runs a last round for whatever still waits.

  // Calls `done` (from the commit thread) once a round that started after this call has
  // finished, with its error if it failed. `flush`, if given, runs at the round's start (it
  // writes what its journal buffered); its error goes to `done` instead.
  void Enqueue(std::function<core::Status()> flush, std::function<void(core::Status)> done);

 private:
  void Run();

  const int fd_;  // Any file of the file system to sync.
  const std::chrono::microseconds interval_;
  std::mutex mutex_;  // Guards waiting_ and stop_.
  std::condition_variable changed_;
  struct Waiter {
    std::function<core::Status()> flush;
    std::function<void(core::Status)> done;
  };
  std::vector<Waiter> waiting_;  // For the next round.
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_STORAGE_GROUP_COMMIT_H_
