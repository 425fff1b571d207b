#ifndef RSP_TESTS_SUPPORT_CHILD_PROCESS_H_
#define RSP_TESTS_SUPPORT_CHILD_PROCESS_H_

#include <chrono>
#include <string>

#include "clients/lib/child_process.h"

namespace rsp::testing {

using clients::ChildProcess;
using clients::ReadPortFile;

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
