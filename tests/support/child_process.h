#ifndef RSP_TESTS_SUPPORT_CHILD_PROCESS_H_
#define RSP_TESTS_SUPPORT_CHILD_PROCESS_H_

#include <signal.h>
#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace rsp::testing {

// A program the test starts and owns: stopped with `stop_signal` and reaped when destroyed.
// (nginx wants SIGTERM: its master stops the workers; SIGKILL would orphan them.)
class ChildProcess {
 public:
  ChildProcess() = default;
  // argv[0] is the program's path; with `output`, its stdout and stderr go to that file.
  explicit ChildProcess(const std::vector<std::string>& argv, int stop_signal = SIGKILL,
                        const std::string& output = "");
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ~ChildProcess();

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }

  // Sends `signal` and waits for the exit; returns the wait status (-1 if not running).
  int Stop(int signal);
  void Signal(int signal) const;  // Sends it and returns at once.
  // Waits up to `timeout` for the program to exit by itself: its wait status, or nothing.
  std::optional<int> WaitFor(std::chrono::milliseconds timeout);

 private:
  pid_t pid_ = -1;
  int stop_signal_ = SIGKILL;
};

// The number a program writes to `path` (e.g. rsp-server --port-file), waiting up to `timeout`;
// 0 when none appeared.
int ReadPortFile(const std::string& path, std::chrono::milliseconds timeout);

// A loopback TCP port that was free a moment ago, for programs that cannot bind port 0 and
// report it (nginx). Callers retry with another one if the program finds it taken.
int PickFreePort();

// True once something accepts TCP connections on 127.0.0.1:port, waiting up to `timeout`.
bool WaitForListener(int port, std::chrono::milliseconds timeout);

// A file whole (a child's log, for a failure's message); empty when it cannot be read.
std::string ReadFile(const std::string& path);

// A fresh folder /tmp/<prefix>.XXXXXX for one test's programs and files, removed with it.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& prefix);
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_CHILD_PROCESS_H_
