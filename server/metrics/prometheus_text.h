#ifndef RSP_SERVER_METRICS_PROMETHEUS_TEXT_H_
#define RSP_SERVER_METRICS_PROMETHEUS_TEXT_H_

#include <string>
#include <vector>

#include "proto/rsp/v1/rsp.pb.h"

// rsp-server's metrics in Prometheus' text exposition format (version 0.0.4): what GetStats
// says of every session, and the process' CPU and memory. A small writer of the format: no
// Debian-packaged C++ client library for Prometheus fits (prometheus-cpp is not in Debian 12).
namespace rsp::server {

namespace pb = ::rsp::v1;

struct SessionMetrics {
  std::string session_id;
  pb::StatsResponse stats;
};

// From /proc/self: what Prometheus' process_* metrics name.
struct ProcessUsage {
  double cpu_seconds = 0.0;  // User and system.
  double resident_bytes = 0.0;
  double virtual_bytes = 0.0;
  double start_time_seconds = 0.0;  // Unix time.
  int open_fds = 0;
  int threads = 0;
};

ProcessUsage ReadProcessUsage();

// Every metric with its HELP and TYPE lines; per-session series carry a session label, stage
// latencies are histograms in seconds (rsp_stage_duration_seconds{session,stage,le}).
std::string PrometheusText(const std::vector<SessionMetrics>& sessions,
                           const ProcessUsage& process);

}  // namespace rsp::server

#endif  // RSP_SERVER_METRICS_PROMETHEUS_TEXT_H_
