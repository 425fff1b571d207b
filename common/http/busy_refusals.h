#ifndef RSP_COMMON_HTTP_BUSY_REFUSALS_H_
#define RSP_COMMON_HTTP_BUSY_REFUSALS_H_

#include <chrono>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace rsp::common {

// Connections a server will not serve (over a connection bound): each is answered 503 at once,
// then kept until the peer has read it, on a thread of its own, so that a flood of them does
// not hold up accepting. Closing with the request unread would reset the connection before the
// client reads the 503, so the request is drained after a half-close, for at most 200 ms.
class BusyRefusals {
 public:
  static constexpr size_t kMaxLingering = 256;  // Beyond: closed at once, unanswered.

  BusyRefusals();
  ~BusyRefusals();  // Closes whatever still lingers.
  BusyRefusals(const BusyRefusals&) = delete;
  BusyRefusals& operator=(const BusyRefusals&) = delete;

  // Answers the connected socket `fd` 503 with `why` and takes it over (closes it).
  void Refuse(int fd, const std::string& why);

 private:
  struct Lingering {
    int fd;
    std::chrono::steady_clock::time_point until;
  };
  void Run();
  void Wake();

  std::mutex mutex_;  // Guards lingering_ and stopping_.
  std::vector<Lingering> lingering_;
  bool stopping_ = false;
  int wake_[2] = {-1, -1};  // A pipe: a byte wakes Run's poll.
  std::thread thread_;
};

}  // namespace rsp::common

#endif  // RSP_COMMON_HTTP_BUSY_REFUSALS_H_
