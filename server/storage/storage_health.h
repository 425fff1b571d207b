#ifndef RSP_SERVER_STORAGE_STORAGE_HEALTH_H_
#define RSP_SERVER_STORAGE_STORAGE_HEALTH_H_

#include <functional>
#include <mutex>
#include <utility>

// Whether every session's journal can be written: the data directory is one file system, so a
// full disk is the server's state, not one session's. The server reports it through its health
// service (NOT_SERVING while any journal cannot write). Thread-safe.
namespace rsp::server {

class StorageHealth {
 public:
  // `changed(healthy)` runs on each change, under this object's lock (keep it short).
  void OnChange(std::function<void(bool)> changed) {
    std::lock_guard<std::mutex> lock(mutex_);
    changed_ = std::move(changed);
  }
  void Failed() { Add(+1); }     // A journal stopped writing...
  void Recovered() { Add(-1); }  // ... and wrote again (or went with its session).
  bool healthy() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return failing_ == 0;
  }

 private:
  void Add(int change) {
    std::lock_guard<std::mutex> lock(mutex_);
    const bool before = failing_ == 0;
    failing_ += change;
    if (changed_ && before != (failing_ == 0)) changed_(failing_ == 0);
  }

  mutable std::mutex mutex_;  // Guards failing_ and changed_.
  int failing_ = 0;           // Journals that cannot write now.
  std::function<void(bool)> changed_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_STORAGE_STORAGE_HEALTH_H_
