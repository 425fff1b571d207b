#ifndef RSP_TESTS_SUPPORT_TEST_DEADLINES_H_
#define RSP_TESTS_SUPPORT_TEST_DEADLINES_H_

#include <chrono>
#include <cstdlib>
#include <functional>
#include <thread>

// The one place tests take their deadlines from: each is what an idle machine needs, times
// RSP_TEST_TIME_SCALE (default 1), so that a loaded machine is given the time it needs.
namespace rsp::testing {

inline double TestTimeScale() {
  static const double scale = [] {
    const char* value = std::getenv("RSP_TEST_TIME_SCALE");
    const double parsed = value ? std::atof(value) : 1.0;
    return parsed >= 1.0 ? parsed : 1.0;
  }();
  return scale;
}

inline std::chrono::milliseconds Scaled(std::chrono::milliseconds deadline) {
  return std::chrono::milliseconds(static_cast<int64_t>(deadline.count() * TestTimeScale()));
}

// Polls `done` until it holds or the scaled deadline passes; whether it held.
inline bool WaitFor(const std::function<bool()>& done, std::chrono::milliseconds deadline) {
  const auto until = std::chrono::steady_clock::now() + Scaled(deadline);
  while (!done()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_TEST_DEADLINES_H_
