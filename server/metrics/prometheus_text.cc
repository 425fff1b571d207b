#include "server/metrics/prometheus_text.h"

#include <unistd.h>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace rsp::server {

namespace {

// A label value with the format's escapes (backslash, double quote, newline).
std::string Escape(const std::string& value) {
  std::string escaped;
  for (const char c : value) {
    if (c == '\\' || c == '"') {
      escaped += '\\';
      escaped += c;
    } else if (c == '\n') {
      escaped += "\\n";
    } else {
      escaped += c;
    }
  }
  return escaped;
}

std::string Number(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  char text[32];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

class Writer {
 public:
  void Family(const char* name, const char* type, const char* help) {
    out_ << "# HELP " << name << ' ' << help << "\n# TYPE " << name << ' ' << type << '\n';
  }
  void Sample(const std::string& name, const std::string& labels, double value) {
    out_ << name;
    if (!labels.empty()) out_ << '{' << labels << '}';
    out_ << ' ' << Number(value) << '\n';
  }
  std::string str() const { return out_.str(); }

 private:
  std::ostringstream out_;
};

std::string SessionLabel(const SessionMetrics& session) {
  return "session=\"" + Escape(session.session_id) + "\"";
}

// One per-session family: `value` of each session's stats.
template <typename Value>
void PerSession(Writer& writer, const std::vector<SessionMetrics>& sessions, const char* name,
                const char* type, const char* help, Value value) {
  writer.Family(name, type, help);
  for (const auto& session : sessions) {
    writer.Sample(name, SessionLabel(session), static_cast<double>(value(session.stats)));
  }
}

}  // namespace

ProcessUsage ReadProcessUsage() {
  ProcessUsage usage;
  std::ifstream stat_file("/proc/self/stat");
  std::string stat((std::istreambuf_iterator<char>(stat_file)), std::istreambuf_iterator<char>());
  const size_t comm_end = stat.rfind(')');
  if (comm_end != std::string::npos) {
    // Fields after the command name, from field 3 (state) on.
    std::istringstream fields(stat.substr(comm_end + 2));
    std::vector<std::string> field;
    for (std::string f; fields >> f;) field.push_back(f);
    const double ticks = static_cast<double>(sysconf(_SC_CLK_TCK));
    const auto at = [&](size_t number) {  // proc(5)'s 1-based field number.
      return number - 3 < field.size() ? std::stod(field[number - 3]) : 0.0;
    };
    usage.cpu_seconds = (at(14) + at(15)) / ticks;
    usage.threads = static_cast<int>(at(20));
    usage.virtual_bytes = at(23);
    usage.resident_bytes = at(24) * static_cast<double>(sysconf(_SC_PAGESIZE));
    std::ifstream boot("/proc/stat");
    for (std::string line; std::getline(boot, line);) {
      if (line.rfind("btime ", 0) == 0) {
        usage.start_time_seconds = std::stod(line.substr(6)) + at(22) / ticks;
        break;
      }
    }
  }
  std::error_code error;
  for (auto it = std::filesystem::directory_iterator("/proc/self/fd", error);
       !error && it != std::filesystem::directory_iterator(); it.increment(error)) {
    ++usage.open_fds;
  }
  return usage;
}

std::string PrometheusText(const std::vector<SessionMetrics>& sessions,
                           const ProcessUsage& process) {
  Writer w;
  w.Family("rsp_sessions", "gauge", "Sessions the server holds.");
  w.Sample("rsp_sessions", "", static_cast<double>(sessions.size()));

  using Stats = pb::StatsResponse;
  PerSession(w, sessions, "rsp_session_applied_messages_total", "counter",
             "Sensor messages applied.", [](const Stats& s) { return s.applied_messages(); });
  PerSession(w, sessions, "rsp_session_rejected_messages_total", "counter",
             "Sensor messages rejected (bad input).",
             [](const Stats& s) { return s.rejected_messages(); });
  PerSession(w, sessions, "rsp_session_duplicate_messages_total", "counter",
             "Messages resent after a reconnect and skipped.",
             [](const Stats& s) { return s.duplicate_messages(); });
  PerSession(w, sessions, "rsp_session_scans_total", "counter", "Scans applied.",
             [](const Stats& s) { return s.scans(); });
  PerSession(w, sessions, "rsp_session_queue_depth", "gauge", "Inputs waiting to be applied.",
             [](const Stats& s) { return s.queue_depth(); });
  PerSession(w, sessions, "rsp_session_queue_capacity", "gauge", "The input queue's bound.",
             [](const Stats& s) { return s.queue_capacity(); });
  PerSession(w, sessions, "rsp_session_watchers", "gauge", "Watch calls following the session.",
             [](const Stats& s) { return s.watchers(); });
  PerSession(w, sessions, "rsp_session_conflated_updates_total", "counter",
             "Updates merged for slow watchers.",
             [](const Stats& s) { return s.conflated_updates(); });
  PerSession(w, sessions, "rsp_session_landmarks", "gauge", "Landmarks in the map.",
             [](const Stats& s) { return s.landmarks(); });
  PerSession(w, sessions, "rsp_session_matched_observations_total", "counter",
             "Observations associated with a landmark.",
             [](const Stats& s) { return s.matched_observations(); });
  PerSession(w, sessions, "rsp_session_trajectory_revisions_total", "counter",
             "Times the estimate revised past poses (the smoother).",
             [](const Stats& s) { return s.trajectory_revisions(); });
  PerSession(w, sessions, "rsp_session_nis_mean", "gauge",
             "Mean normalized innovation squared per observation in the monitor's window "
             "(expectation 2).",
             [](const Stats& s) { return s.consistency().nis_mean(); });

  // The consistency state as an enum: one series per state, 1 for the current one.
  w.Family("rsp_session_health", "gauge",
           "The consistency monitor's state (1: the session is in it).");
  for (const auto& session : sessions) {
    for (const auto state : {pb::HEALTH_CONSISTENT, pb::HEALTH_DEGRADED, pb::HEALTH_DIVERGED}) {
      std::string name = pb::HealthState_Name(state).substr(std::string("HEALTH_").size());
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      w.Sample("rsp_session_health", SessionLabel(session) + ",state=\"" + name + "\"",
               session.stats.consistency().state() == state ? 1.0 : 0.0);
    }
  }

  w.Family("rsp_stage_duration_seconds", "histogram",
           "Time per pipeline stage and per worker step, by session.");
  for (const auto& session : sessions) {
    for (const auto& stage : session.stats.stages()) {
      const std::string labels = SessionLabel(session) + ",stage=\"" + Escape(stage.stage()) + "\"";
      uint64_t cumulative = 0;
      for (int i = 0; i < stage.bucket_counts_size(); ++i) {
        cumulative += stage.bucket_counts(i);
        const std::string le = i < stage.bucket_upper_ms_size()
                                   ? Number(stage.bucket_upper_ms(i) / 1e3)
                                   : std::string("+Inf");
        w.Sample("rsp_stage_duration_seconds_bucket", labels + ",le=\"" + le + "\"",
                 static_cast<double>(cumulative));
      }
      if (stage.bucket_counts_size() <= stage.bucket_upper_ms_size()) {
        w.Sample("rsp_stage_duration_seconds_bucket", labels + ",le=\"+Inf\"",
                 static_cast<double>(stage.count()));
      }
      w.Sample("rsp_stage_duration_seconds_sum", labels,
               stage.mean_ms() * static_cast<double>(stage.count()) / 1e3);
      w.Sample("rsp_stage_duration_seconds_count", labels, static_cast<double>(stage.count()));
    }
  }

  w.Family("process_cpu_seconds_total", "counter", "User and system CPU time spent.");
  w.Sample("process_cpu_seconds_total", "", process.cpu_seconds);
  w.Family("process_resident_memory_bytes", "gauge", "Resident memory size.");
  w.Sample("process_resident_memory_bytes", "", process.resident_bytes);
  w.Family("process_virtual_memory_bytes", "gauge", "Virtual memory size.");
  w.Sample("process_virtual_memory_bytes", "", process.virtual_bytes);
  w.Family("process_start_time_seconds", "gauge", "Start time since the Unix epoch.");
  w.Sample("process_start_time_seconds", "", process.start_time_seconds);
  w.Family("process_open_fds", "gauge", "Open file descriptors.");
  w.Sample("process_open_fds", "", process.open_fds);
  w.Family("process_threads", "gauge", "Threads of the process.");
  w.Sample("process_threads", "", process.threads);
  return w.str();
}

}  // namespace rsp::server
