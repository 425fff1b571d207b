#ifndef RSP_SERVER_RSP_SERVER_H_
#define RSP_SERVER_RSP_SERVER_H_

#include <grpcpp/server.h>

#include <memory>
#include <string>
#include <vector>

#include "common/http/http_server.h"
#include "server/api/slam_service.h"
#include "server/security/access_control.h"
#include "server/security/server_tls.h"
#include "server/session/session_registry.h"
#include "server/storage/data_directory.h"

namespace rsp::server {

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // Port 0 picks a free one.
  int max_sessions = 100;
  int max_message_bytes = 4 << 20;  // Larger sensor messages are rejected.
  int input_queue_capacity = 4096;
  int watcher_queue_capacity = 64;
  size_t max_trajectory_poses = 1 << 20;  // Per session, kept for GetTrajectory.
  // Memory all sessions together may reserve (Session::EstimateMemoryBytes each); beyond it
  // CreateSession fails RESOURCE_EXHAUSTED. 0: three quarters of the memory this process may
  // use (the machine's, or its cgroup's limit if lower).
  size_t max_memory_bytes = 0;
  int max_landmarks = 10000;  // The largest maintenance.max_landmarks a session may ask for.
  // Where sessions are kept across restarts (empty: in memory only), and when an acknowledged
  // input is on disk (FsyncPolicy).
  std::string data_dir;
  FsyncPolicy fsync = FsyncPolicy::kBatch;
  std::chrono::microseconds fsync_interval{std::chrono::milliseconds(20)};  // For kBatch.
  uint64_t snapshot_records = 20000;  // A session snapshot every this many inputs; 0: none.
  // Prometheus metrics over plain HTTP at /metrics on this HOST:PORT (empty: none). They name
  // every session and are not authenticated: off loopback only with `insecure`.
  std::string metrics_listen;
  // Host names /metrics answers for besides localhost, IP literals and metrics_listen's host.
  std::vector<std::string> metrics_allowed_hosts;

  // Security. Off loopback the server needs TLS and principals, unless `insecure`.
  ServerTls tls;
  std::string principals_file;  // Principals (Principals); empty: no authentication.
  std::string audit_log;        // Audit lines to this file; empty: to the server's log.
  bool insecure = false;
  // Quotas (0: no limit); a principal's own limits override the first and the last.
  int max_sessions_per_principal = 0;
  int max_streams_per_session = 8;
  double max_stream_rate = 0.0;  // Messages per second per principal per session.
  uint64_t max_sequence_gap = 1000;
  // How long a team session's inputs wait for a robot that has gone silent before they are
  // applied without it (its later inputs come too late for sightings with the others), ms.
  int team_wait_ms = 500;
  // Threads the sessions run on (server/session/worker_pool.h); 0: the machine's cores.
  int workers = 0;

  core::Status Validate() const;
};

// Three quarters of the memory this process may use: physical memory, or the cgroup's limit
// (a container's) when lower.
size_t DefaultMemoryBudget();

// A running rsp-server: the SlamService plus gRPC health checking and server reflection.
class RspServer {
 public:
  static core::Status Start(const ServerOptions& options, std::unique_ptr<RspServer>* server);
  ~RspServer();

  int port() const { return port_; }
  int metrics_port() const { return metrics_ ? metrics_->port() : 0; }  // 0: no metrics.
  size_t memory_budget_bytes() const { return registry_.limits().max_memory_bytes; }
  SessionRegistry& registry() { return registry_; }

  // What Start found in the data directory and restored, for the log.
  struct Restored {
    int sessions = 0;
    uint64_t records = 0;  // Replayed after the snapshots.
    double seconds = 0.0;
    std::vector<std::string> problems;  // Sessions not restored, journals cut: one line each.
  };
  const Restored& restored() const { return restored_; }

  // Graceful stop: refuse new sessions, let every session apply what it has queued and send
  // its watchers a final update, then end the remaining calls. Idempotent.
  void Shutdown();

 private:
  RspServer(const ServerOptions& options, std::shared_ptr<DataDirectory> data,
            std::optional<Principals> principals, std::shared_ptr<spdlog::logger> audit);
  // Rebuilds every stored session from its journal (before the server listens).
  void RestoreSessions();
  void ServeMetrics(const common::Request& request, common::ResponseWriter& response);

  std::shared_ptr<DataDirectory> data_;  // Null without --data-dir.
  SessionRegistry registry_;
  AccessControl access_;
  SlamServiceImpl service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<common::HttpServer> metrics_;
  int port_ = 0;
  bool stopped_ = false;
  Restored restored_;
};

}  // namespace rsp::server

#endif  // RSP_SERVER_RSP_SERVER_H_
