// rsp-server: hosts SLAM sessions over gRPC until SIGINT or SIGTERM, then stops gracefully.
#include <spdlog/spdlog.h>

#include <csignal>
#include <fstream>
#include <iostream>
#include <string>

#include "common/command_line.h"
#include "server/rsp_server.h"

int main(int argc, char** argv) {
  rsp::server::ServerOptions options;
  std::string port_file, log_level = "info";
  CLI::App app(
      "Hosts many SLAM sessions behind the rsp.v1.SlamService gRPC API (plus grpc.health.v1 and "
      "server reflection) until SIGINT or SIGTERM.",
      "rsp-server");
  app.add_option("--listen", options.listen, "address to listen on (port 0 picks one)")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  app.add_option("--port-file", port_file, "write the chosen port to FILE once listening");
  std::string metrics_port_file;
  app.add_option("--metrics-listen", options.metrics_listen,
                 "also serve Prometheus metrics over HTTP at /metrics on HOST:PORT (port 0 picks "
                 "one; off loopback only with --insecure: the metrics are not authenticated)")
      ->check(rsp::common::kHostPort);
  app.add_option("--metrics-allowed-host", options.metrics_allowed_hosts,
                 "a Host name /metrics answers for (repeatable; localhost, IP literals and the "
                 "--metrics-listen host always are): others get 421 (DNS rebinding)");
  app.add_option("--metrics-port-file", metrics_port_file,
                 "write the metrics port to FILE once listening");
  app.add_option("--max-sessions", options.max_sessions, "sessions held at once")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--max-message-bytes", options.max_message_bytes,
                 "largest message accepted or sent")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--queue", options.input_queue_capacity, "per-session input queue bound")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--watcher-queue", options.watcher_queue_capacity,
                 "per-watcher update queue bound before conflation")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--max-memory", options.max_memory_bytes,
                 "memory all sessions may reserve, e.g. 8GiB (each reserves its worst case: "
                 "filter at max_landmarks, full queue, full trajectory); 0: 3/4 of the "
                 "machine's or the container's memory")
      ->transform(CLI::AsSizeValue(false))
      ->capture_default_str();
  app.add_option("--max-landmarks", options.max_landmarks,
                 "the largest maintenance.max_landmarks a session may ask for")
      ->check(CLI::Range(1, rsp::core::MapMaintenanceOptions::kMaxLandmarks))
      ->capture_default_str();
  app.add_option("--max-trajectory-poses", options.max_trajectory_poses,
                 "poses each session keeps for GetTrajectory (older ones are forgotten)")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--data-dir", options.data_dir,
                 "keep sessions here (a journal of their inputs; restored on start); empty: "
                 "in memory only");
  std::string fsync = rsp::server::FsyncPolicyName(options.fsync);
  app.add_option("--fsync", fsync,
                 "with --data-dir, when an acknowledged input is on disk: always (fdatasync "
                 "before each ack batch), batch (one syncfs for all sessions every "
                 "--fsync-interval-ms; acks wait for it), never (written to the kernel: "
                 "survives a killed server, not a power cut)")
      ->check(CLI::IsMember({"always", "batch", "never"}))
      ->capture_default_str();
  double fsync_interval_ms = 20.0;
  app.add_option("--fsync-interval-ms", fsync_interval_ms, "the batch policy's group commit")
      ->check(CLI::Range(0.1, 1000.0))
      ->capture_default_str();
  app.add_option("--snapshot-every", options.snapshot_records,
                 "with --data-dir, a session's snapshot every this many inputs (a restart "
                 "replays at most that many); 0: none (a restart replays everything)")
      ->capture_default_str();
  auto* security = app.add_option_group("Security");
  security->add_option("--tls-cert", options.tls.cert_file, "TLS: the server's certificate (PEM)")
      ->check(CLI::ExistingFile);
  security->add_option("--tls-key", options.tls.key_file, "TLS: its private key (PEM)")
      ->check(CLI::ExistingFile);
  security
      ->add_option("--tls-client-ca", options.tls.client_ca_file,
                   "verify client certificates against this CA (mutual TLS); a verified "
                   "certificate's subject CN can name the caller's principal")
      ->check(CLI::ExistingFile);
  security->add_flag("--require-client-cert", options.tls.require_client_certificate,
                     "refuse TLS handshakes without a client certificate of --tls-client-ca");
  security
      ->add_option("--principals", options.principals_file,
                   "authenticate every call (health excepted) against this JSON file of "
                   "principals, their roles and token hashes; without it every caller "
                   "is an anonymous admin")
      ->check(CLI::ExistingFile);
  security->add_option("--audit-log", options.audit_log,
                       "append an audit line per create, delete and denied call to this file "
                       "(default: the server's log)");
  security->add_flag("--insecure", options.insecure,
                     "allow plaintext and anonymous callers off loopback");
  security
      ->add_option("--max-sessions-per-principal", options.max_sessions_per_principal,
                   "sessions one principal may hold (0: no limit)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  security
      ->add_option("--max-streams-per-session", options.max_streams_per_session,
                   "sensor streams open at once into one session (0: no limit)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  security
      ->add_option("--max-stream-rate", options.max_stream_rate,
                   "inputs per second one principal may send into one session (a batch counts "
                   "its inputs), all its streams together, with a burst of one second's worth; "
                   "beyond it messages are rejected (0: no limit)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  security
      ->add_option("--max-sequence-gap", options.max_sequence_gap,
                   "how far past its stream's last sequence a message may jump; one "
                   "further ahead is refused (OUT_OF_RANGE) rather than applied")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--team-wait-ms", options.team_wait_ms,
                 "how long a team session's inputs wait for a robot gone silent before they are "
                 "applied without it")
      ->check(CLI::Range(1, 60000))
      ->capture_default_str();
  app.add_option("--workers", options.workers,
                 "threads the sessions run on, a turn at a time each (0: the machine's cores)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  app.add_option("--log-level", log_level, "log level")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->capture_default_str();
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  options.fsync = *rsp::server::ParseFsyncPolicy(fsync);
  options.fsync_interval = std::chrono::microseconds(static_cast<int64_t>(fsync_interval_ms * 1e3));

  const sigset_t signals = rsp::common::BlockStopSignals();

  std::unique_ptr<rsp::server::RspServer> server;
  const rsp::core::Status status = rsp::server::RspServer::Start(options, &server);
  if (!status.ok()) {
    std::cerr << "rsp-server: " << status.message() << "\n";
    return 1;
  }
  if (!options.data_dir.empty()) {
    const auto& restored = server->restored();
    spdlog::info(
        "data directory {} (fsync {}): {} sessions restored from {} journal records in "
        "{:.3f} s (after their snapshots)",
        options.data_dir, fsync, restored.sessions, restored.records, restored.seconds);
    for (const auto& problem : restored.problems) spdlog::warn("{}", problem);
  }
  const std::string host = options.listen.substr(0, options.listen.rfind(':'));
  spdlog::info("rsp-server listening on {}:{} ({}{}); memory budget {} MiB", host, server->port(),
               options.tls.enabled() ? "TLS" : "plaintext",
               options.principals_file.empty() ? ", no authentication" : ", authenticated",
               server->memory_budget_bytes() >> 20);
  if (server->metrics_port() != 0) {
    spdlog::info("metrics (Prometheus) on http://{}:{}/metrics",
                 options.metrics_listen.substr(0, options.metrics_listen.rfind(':')),
                 server->metrics_port());
  }
  for (const auto& [file, port] : {std::pair{port_file, server->port()},
                                   std::pair{metrics_port_file, server->metrics_port()}}) {
    if (!file.empty() && !rsp::common::WritePortFile(file, port)) {
      std::cerr << "rsp-server: cannot write " << file << "\n";
      server->Shutdown();
      return 1;
    }
  }
  const int signal = rsp::common::WaitForStopSignal(signals);
  spdlog::info("rsp-server: signal {}, finishing in-flight work", signal);
  server->Shutdown();
  spdlog::info("rsp-server stopped");
  return 0;
}
