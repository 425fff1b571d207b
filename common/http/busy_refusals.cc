#include "common/http/busy_refusals.h"

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>

namespace rsp::common {

namespace {

constexpr auto kLinger = std::chrono::milliseconds(200);

}  // namespace

BusyRefusals::BusyRefusals() {
  if (::pipe(wake_) != 0) wake_[0] = wake_[1] = -1;  // Then Run polls on a short timer.
  thread_ = std::thread([this] { Run(); });
}

BusyRefusals::~BusyRefusals() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  Wake();
  thread_.join();
  for (const Lingering& each : lingering_) ::close(each.fd);
  for (const int fd : wake_) {
    if (fd >= 0) ::close(fd);
  }
}

void BusyRefusals::Refuse(int fd, const std::string& why) {
  const std::string body = why + "\n";
  const std::string reply =
      "HTTP/1.1 503 Service Unavailable\r\nServer: rsp\r\n"
      "Content-Type: text/plain\r\nConnection: close\r\nContent-Length: " +
      std::to_string(body.size()) + "\r\n\r\n" + body;
  // A fresh socket's send buffer takes a reply this small whole, without waiting.
  const ssize_t sent = ::send(fd, reply.data(), reply.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  ::shutdown(fd, SHUT_WR);
  std::lock_guard<std::mutex> lock(mutex_);
  if (sent < 0 || stopping_ || lingering_.size() >= kMaxLingering) {
    ::close(fd);
    return;
  }
  lingering_.push_back({fd, std::chrono::steady_clock::now() + kLinger});
  Wake();
}

void BusyRefusals::Wake() {
  if (wake_[1] < 0) return;
  const char byte = 0;
  [[maybe_unused]] const ssize_t ignored = ::write(wake_[1], &byte, 1);
}

void BusyRefusals::Run() {
  std::vector<pollfd> polled;
  std::array<char, 4096> drain;
  for (;;) {
    const auto now = std::chrono::steady_clock::now();
    auto next = now + std::chrono::seconds(1);
    polled.clear();
    polled.push_back({wake_[0], POLLIN, 0});
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) return;
      // Past their time: closed; the rest are polled.
      auto kept = std::remove_if(lingering_.begin(), lingering_.end(), [&](const Lingering& l) {
        if (l.until > now) return false;
        ::close(l.fd);
        return true;
      });
      lingering_.erase(kept, lingering_.end());
      for (const Lingering& each : lingering_) {
        polled.push_back({each.fd, POLLIN, 0});
        next = std::min(next, each.until);
      }
    }
    const auto wait = std::chrono::ceil<std::chrono::milliseconds>(next - now).count();
    const int timeout = wake_[0] < 0 ? 10 : static_cast<int>(std::max<int64_t>(wait, 0));
    if (::poll(polled.data(), polled.size(), timeout) <= 0) continue;
    if (polled[0].revents & POLLIN) {
      [[maybe_unused]] const ssize_t ignored = ::read(wake_[0], drain.data(), drain.size());
    }
    std::lock_guard<std::mutex> lock(mutex_);
    for (size_t k = 1; k < polled.size(); ++k) {
      if (polled[k].revents == 0) continue;
      const ssize_t n = ::recv(polled[k].fd, drain.data(), drain.size(), MSG_DONTWAIT);
      if (n > 0 || (n < 0 && (errno == EAGAIN || errno == EINTR))) continue;
      // The peer closed (it has read the 503) or the link failed: done with it.
      const auto it = std::find_if(lingering_.begin(), lingering_.end(),
                                   [&](const Lingering& l) { return l.fd == polled[k].fd; });
      if (it != lingering_.end()) {
        ::close(it->fd);
        lingering_.erase(it);
      }
    }
  }
}

}  // namespace rsp::common
