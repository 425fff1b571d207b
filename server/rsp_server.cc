#include "server/rsp_server.h"

#include <absl/synchronization/mutex.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>

#include "common/transport_security.h"
#include "core/common/validate.h"
#include "proto/config_options.h"
#include "proto/conversion.h"
#include "proto/map_file.h"
#include "server/api/session_conversion.h"
#include "server/metrics/prometheus_text.h"
#include "server/storage/journal_file.h"

namespace rsp::server {

namespace pb = ::rsp::v1;

core::Status ServerOptions::Validate() const {
  if (listen.empty()) return core::Status::InvalidArgument("--listen must be HOST:PORT");
  if (max_sessions < 1) return core::Status::InvalidArgument("--max-sessions must be >= 1");
  if (max_message_bytes < 1024) {
    return core::Status::InvalidArgument("--max-message-bytes must be >= 1024");
  }
  // A journal record holds a message and its envelope; past 64 MiB a record is damage to the
  // reader, so a larger message would be acknowledged and then lost at the next restart.
  constexpr int kMaxMessageBytes = static_cast<int>(kMaxRecordBytes - (1u << 20));
  if (max_message_bytes > kMaxMessageBytes) {
    return core::Status::InvalidArgument(
        "--max-message-bytes must be <= " + std::to_string(kMaxMessageBytes) +
        " (63 MiB): a journal record holds at most 64 MiB");
  }
  if (input_queue_capacity < 1) return core::Status::InvalidArgument("--queue must be >= 1");
  if (watcher_queue_capacity < 1) {
    return core::Status::InvalidArgument("--watcher-queue must be >= 1");
  }
  RSP_RETURN_IF_ERROR(tls.Validate());
  if (!insecure && !common::IsLoopback(listen)) {
    if (!tls.enabled()) {
      return core::Status::InvalidArgument(
          "listening on " + listen +
          " (not loopback) in plaintext: give --tls-cert and --tls-key, or --insecure");
    }
    if (principals_file.empty()) {
      return core::Status::InvalidArgument(
          "listening on " + listen +
          " (not loopback) lets anyone in: give --principals, or --insecure");
    }
  }
  if (!metrics_listen.empty() && !insecure && !common::IsLoopback(metrics_listen)) {
    return core::Status::InvalidArgument(
        "--metrics-listen " + metrics_listen +
        " (not loopback): the metrics are plaintext and name every session; give --insecure");
  }
  if (max_sessions_per_principal < 0 || max_streams_per_session < 0 || !(max_stream_rate >= 0.0) ||
      max_sequence_gap < 1) {
    return core::Status::InvalidArgument(
        "quotas must be >= 0 (0: no limit) and --max-sequence-gap >= 1");
  }
  if (team_wait_ms < 1 || team_wait_ms > 60000) {
    return core::Status::InvalidArgument("--team-wait-ms must be in [1, 60000]");
  }
  if (fsync_interval.count() < 100 || fsync_interval > std::chrono::seconds(1)) {
    return core::Status::InvalidArgument("--fsync-interval-ms must be in [0.1, 1000]");
  }
  return core::CheckCount(max_landmarks, 1, core::MapMaintenanceOptions::kMaxLandmarks,
                          "--max-landmarks");
}

size_t DefaultMemoryBudget() {
  double bytes = static_cast<double>(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGESIZE);
  std::ifstream cgroup("/sys/fs/cgroup/memory.max");  // cgroup v2; "max" when unlimited.
  double limit = 0.0;
  if (cgroup >> limit && limit > 0.0) bytes = std::min(bytes, limit);
  return static_cast<size_t>(0.75 * bytes);
}

namespace {

RegistryLimits ToRegistryLimits(const ServerOptions& options) {
  RegistryLimits limits;
  limits.max_sessions = options.max_sessions;
  limits.max_memory_bytes =
      options.max_memory_bytes > 0 ? options.max_memory_bytes : DefaultMemoryBudget();
  limits.max_landmarks = options.max_landmarks;
  limits.session.input_queue_capacity = options.input_queue_capacity;
  limits.session.watcher_queue_capacity = options.watcher_queue_capacity;
  limits.session.max_trajectory_poses = options.max_trajectory_poses;
  limits.session.max_sequence_gap = options.max_sequence_gap;
  limits.session.team_wait = std::chrono::milliseconds(options.team_wait_ms);
  limits.session.workers = std::make_shared<WorkerPool>(options.workers);
  return limits;
}

ServiceLimits ToServiceLimits(const ServerOptions& options) {
  ServiceLimits limits;
  limits.max_message_bytes = static_cast<size_t>(options.max_message_bytes);
  limits.max_sessions_per_principal = options.max_sessions_per_principal;
  limits.max_streams_per_session = options.max_streams_per_session;
  limits.max_messages_per_second = options.max_stream_rate;
  return limits;
}

}  // namespace

RspServer::RspServer(const ServerOptions& options, std::shared_ptr<DataDirectory> data,
                     std::optional<Principals> principals, std::shared_ptr<spdlog::logger> audit)
    : data_(std::move(data)),
      registry_(ToRegistryLimits(options), data_),
      access_(std::move(principals), std::move(audit)),
      service_(&registry_, ToServiceLimits(options), &access_) {}

void RspServer::RestoreSessions() {
  const auto start = std::chrono::steady_clock::now();
  for (auto& stored : data_->List(&restored_.problems)) {
    const pb::CreateSessionRequest& request = stored.stored.request();
    core::ValidPipelineOptions options;
    core::PoseEstimate initial;
    core::Status status = proto::FromProto(request.config(), &options);
    if (status.ok()) status = proto::FromProto(request, &initial);
    std::shared_ptr<const core::TeamSetup> team;
    if (status.ok()) status = TeamFromProto(request, &team);
    std::shared_ptr<core::StartingMap> map;
    if (status.ok() && !stored.stored.map_file().empty()) {  // A session from a saved map.
      pb::SavedMap saved;
      map = std::make_shared<core::StartingMap>();
      status = proto::DecodeMapFile(stored.stored.map_file(), &saved);
      if (status.ok()) {
        status = proto::ToStartingMap(saved,
                                      request.mode() == pb::SESSION_MODE_LOCALIZATION
                                          ? core::MapMode::kLocalization
                                          : core::MapMode::kContinue,
                                      request.relocalize(), map.get());
      }
    }
    const auto journal = stored.journal;
    // The reactor's own decoding: a replayed message becomes the input it was.
    auto decode = [options](const spb::JournalRecord& record, SensorInput* input) {
      pb::SensorMessage message;
      if (!message.ParseFromString(record.message())) {
        return core::Status{core::StatusCode::kDataLoss,
                            "a journal record's message does not parse"};
      }
      input->rejected = FromProto(message, record.stream_id(), *options, input);
      input->wire = record.message();
      return core::Status::Ok();
    };
    SessionJournal replayed{journal, [journal, decode](const auto& load, const auto& apply) {
                              return journal->Replay(decode, load, apply);
                            }};
    std::shared_ptr<Session> session;
    if (status.ok()) {
      status = registry_.Restore(stored.id, options, initial, std::move(replayed), &session,
                                 {"", std::move(map), stored.stored.owner(), std::move(team)});
    }
    if (status.code() == core::StatusCode::kDataLoss) {  // Damaged: kept aside, id held.
      restored_.problems.push_back("session '" + stored.id + "' not restored: " + status.message() +
                                   "; quarantined in " +
                                   data_->Quarantine(stored.id, status.message()));
      continue;
    }
    if (!status.ok()) {
      restored_.problems.push_back("session '" + stored.id +
                                   "' not restored (its data is kept): " + status.message());
      continue;
    }
    ++restored_.sessions;
    restored_.records += journal->records() - journal->snapshot_records();
    for (const auto& note : journal->notes()) {
      restored_.problems.push_back("session '" + stored.id + "': " + note);
    }
  }
  restored_.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

core::Status RspServer::Start(const ServerOptions& options, std::unique_ptr<RspServer>* server) {
  RSP_RETURN_IF_ERROR(options.Validate());
  std::shared_ptr<DataDirectory> data;
  if (!options.data_dir.empty()) {
    RSP_RETURN_IF_ERROR(DataDirectory::Open(
        {options.data_dir, options.fsync, options.fsync_interval, options.snapshot_records},
        &data));
  }
  std::shared_ptr<grpc::ServerCredentials> credentials;
  RSP_RETURN_IF_ERROR(MakeServerCredentials(options.tls, &credentials));
  std::optional<Principals> principals;
  if (!options.principals_file.empty()) {
    principals.emplace();
    RSP_RETURN_IF_ERROR(Principals::Load(options.principals_file, &*principals));
  }
  std::shared_ptr<spdlog::logger> audit;
  if (!options.audit_log.empty()) {
    try {  // Appended to; a line is on disk when the call's outcome is.
      audit = std::make_shared<spdlog::logger>(
          "audit", std::make_shared<spdlog::sinks::basic_file_sink_mt>(options.audit_log));
      audit->flush_on(spdlog::level::info);
    } catch (const spdlog::spdlog_ex& error) {
      return core::Status::InvalidArgument("--audit-log " + options.audit_log + ": " +
                                           error.what());
    }
  }
  std::unique_ptr<RspServer> created(
      new RspServer(options, data, std::move(principals), std::move(audit)));
  // Every stored session is back before the server listens, so before it reports SERVING.
  if (data) created->RestoreSessions();
  // Debian builds abseil without NDEBUG, so every one of gRPC's internal absl::Mutex locks also
  // updated a lock-order graph for deadlock detection: measured at 1-2% of the server's CPU
  // under load (load_bench, 100 sessions). gRPC's own locking is not ours to debug.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, credentials, &created->port_);
  // gRPC sets SO_REUSEPORT by default: a second server on the same port would start and split
  // the calls with the first. It must fail instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // gRPC itself cuts calls at twice the limit; below that the service rejects an oversized
  // sensor message precisely (RESOURCE_EXHAUSTED with its size) and the stream goes on.
  builder.SetMaxReceiveMessageSize(2 * options.max_message_bytes);
  builder.SetMaxSendMessageSize(options.max_message_bytes);
  builder.RegisterService(&created->service_);
  created->server_ = builder.BuildAndStart();
  if (!created->server_ || created->port_ == 0) {
    return {core::StatusCode::kUnavailable, "cannot listen on " + options.listen};
  }
  if (data) {
    // A journal that cannot write (a full disk) is the data directory's state, so the server's:
    // NOT_SERVING until every journal writes again.
    grpc::HealthCheckServiceInterface* health = created->server_->GetHealthCheckService();
    data->health()->OnChange([health](bool healthy) {
      health->SetServingStatus(healthy);
      if (healthy) {
        spdlog::info("health SERVING: every session's journal writes again");
      } else {
        spdlog::error("health NOT_SERVING: a session's journal cannot be written");
      }
    });
  }
  if (!options.metrics_listen.empty()) {
    RspServer* raw = created.get();
    common::HttpServerOptions http;
    http.listen = options.metrics_listen;
    http.allowed_hosts = options.metrics_allowed_hosts;
    RSP_RETURN_IF_ERROR(common::HttpServer::Start(
        http,
        [raw](const common::Request& request, common::ResponseWriter& response) {
          raw->ServeMetrics(request, response);
        },
        &created->metrics_));
  }
  *server = std::move(created);
  return core::Status::Ok();
}

RspServer::~RspServer() { Shutdown(); }

void RspServer::ServeMetrics(const common::Request& request, common::ResponseWriter& response) {
  if (request.path != "/metrics") {
    response.Send(404, "text/plain", "rsp-server serves /metrics only\n");
    return;
  }
  if (request.method != "GET" && request.method != "HEAD") {
    response.Send(405, "text/plain", "GET /metrics\n");
    return;
  }
  std::vector<SessionMetrics> sessions;
  for (const auto& session : registry_.List()) {
    SessionMetrics& metric = sessions.emplace_back();
    metric.session_id = session->id();
    ToProto(session->Stats(), &metric.stats);
  }
  response.Send(200, "text/plain; version=0.0.4; charset=utf-8",
                PrometheusText(sessions, ReadProcessUsage()));
}

void RspServer::Shutdown() {
  if (stopped_) return;
  stopped_ = true;
  if (metrics_) metrics_->Stop();
  service_.StopAccepting();
  if (data_) data_->health()->OnChange(nullptr);  // The health service goes with server_.
  registry_.CloseAll();
  if (!server_) return;  // It never listened (Start failed).
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  server_->Wait();
}

}  // namespace rsp::server
