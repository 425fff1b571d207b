#ifndef RSP_SERVER_API_REACTOR_LINK_H_
#define RSP_SERVER_API_REACTOR_LINK_H_

#include <mutex>

namespace rsp::server {

// Forwards session callbacks to a reactor until the reactor is gone (it may end before the
// session has applied everything it queued).
template <typename Reactor>
class ReactorLink {
 public:
  explicit ReactorLink(Reactor* reactor) : reactor_(reactor) {}
  template <typename F>
  void Call(F&& f) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (reactor_) f(reactor_);
  }
  void Detach() {
    std::lock_guard<std::mutex> lock(mutex_);
    reactor_ = nullptr;
  }

 private:
  std::mutex mutex_;
  Reactor* reactor_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_API_REACTOR_LINK_H_
