#ifndef RSP_COMMON_JOB_THREAD_H_
#define RSP_COMMON_JOB_THREAD_H_

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

namespace rsp::common {

// Runs jobs one after another on its own thread: the server builds sessions there (a large
// filter never holds a gRPC thread) and writes snapshots there (in the background). The destructor
// runs every job posted, then joins.
class JobThread {
 public:
  JobThread();
  ~JobThread();
  void Post(std::function<void()> job);

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::function<void()>> jobs_;
  bool stopping_ = false;
  std::thread thread_;  // Last: started once the rest is ready.
};

}  // namespace rsp::common

#endif  // RSP_COMMON_JOB_THREAD_H_
