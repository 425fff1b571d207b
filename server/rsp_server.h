#ifndef RSP_SERVER_RSP_SERVER_H_
#define RSP_SERVER_RSP_SERVER_H_

#include <grpcpp/server.h>

#include <memory>
#include <string>

#include "server/api/slam_service.h"
#include "server/session/session_registry.h"

namespace rsp::server {

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // Port 0 picks a free one.
  int max_sessions = 100;
  int max_message_bytes = 4 << 20;  // Larger sensor messages are rejected.
  int input_queue_capacity = 4096;
  int watcher_queue_capacity = 64;

  core::Status Validate() const;
};

// A running rsp-server: the SlamService plus gRPC health checking and server reflection.
class RspServer {
 public:
  static core::Status Start(const ServerOptions& options, std::unique_ptr<RspServer>* server);
  ~RspServer();

  int port() const { return port_; }
  SessionRegistry& registry() { return registry_; }

  // Graceful stop: refuse new sessions, let every session apply what it has queued and send
  // its watchers a final update, then end the remaining calls. Idempotent.
  void Shutdown();

 private:
  explicit RspServer(const ServerOptions& options);

  SessionRegistry registry_;
  api::SlamServiceImpl service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_RSP_SERVER_H_
