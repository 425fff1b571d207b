#ifndef RSP_CLIENTS_LIB_LOCAL_SERVER_H_
#define RSP_CLIENTS_LIB_LOCAL_SERVER_H_

#include <chrono>
#include <memory>
#include <string>

#include "clients/lib/child_process.h"
#include "core/common/status.h"

// An rsp-server of the client's own, as a child process on a free loopback port: what rsp-eval
// streams to when it is given no --server. A client is never built from the server's code; it
// starts the server program (Cartographer's cloud client does the same).
namespace rsp::clients {

// rsp-server beside the running program (/proc/self/exe's folder), else the first on PATH;
// empty when there is neither.
std::string FindServerBinary();

class LocalServer {
 public:
  // Runs `binary` (empty: FindServerBinary()) with `--listen 127.0.0.1:0` and waits, up to
  // `timeout`, until its health service says SERVING; its log goes to this process' stderr.
  // NOT_FOUND when there is no binary, UNAVAILABLE when it does not come up.
  static core::Status Start(const std::string& binary, std::chrono::milliseconds timeout,
                            std::unique_ptr<LocalServer>* server);
  // Stops the server (SIGTERM, so that it drains its sessions) and removes its scratch folder.
  ~LocalServer();

  const std::string& address() const { return address_; }  // 127.0.0.1:PORT

 private:
  LocalServer() = default;

  std::string folder_;  // Its port file: made for it, removed with it.
  ChildProcess process_;
  std::string address_;
};

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_LIB_LOCAL_SERVER_H_
