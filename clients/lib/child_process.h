#ifndef RSP_CLIENTS_LIB_CHILD_PROCESS_H_
#define RSP_CLIENTS_LIB_CHILD_PROCESS_H_

#include <signal.h>
#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

// Programs started and owned by a client or a test: rsp-eval's local rsp-server, the tests'
// servers, robots and proxies.
namespace rsp::clients {

// A program started and owned here: stopped with `stop_signal` and reaped when destroyed.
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

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_LIB_CHILD_PROCESS_H_
