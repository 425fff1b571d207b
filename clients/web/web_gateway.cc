#include "clients/web/web_gateway.h"

#include <condition_variable>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "clients/lib/rsp_client.h"
#include "clients/map/map_formats.h"
#include "clients/web/web_assets.h"
#include "common/transport_security.h"
#include "proto/conversion.h"
#include "proto/map_file.h"

namespace rsp::clients {
namespace {

using nlohmann::json;

// Unary calls for a browser: short, so that a page never hangs on a stuck server.
constexpr std::chrono::seconds kCallDeadline{10};

std::string ShortEnum(const std::string& name, const std::string& prefix) {
  return name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
}

json PoseJson(const core::PoseEstimate& estimate) {
  json covariance = json::array();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) covariance.push_back(estimate.covariance(r, c));
  }
  return {{"x", estimate.pose.x},
          {"y", estimate.pose.y},
          {"theta", estimate.pose.theta},
          {"cov", covariance}};
}

json LandmarkJson(const core::LandmarkEstimate& landmark) {
  json out = {
      {"id", landmark.id},
      {"x", landmark.position.x()},
      {"y", landmark.position.y()},
      {"cov", {landmark.covariance(0, 0), landmark.covariance(0, 1), landmark.covariance(1, 1)}},
      {"confirmed", landmark.status == core::LandmarkStatus::kConfirmed},
      {"sightings", landmark.sightings}};
  if (landmark.known_id != core::kNoKnownId) out["known_id"] = landmark.known_id;
  return out;
}

json ConsistencyJson(const pb::ConsistencyStatus& status) {
  return {{"state", ShortEnum(pb::HealthState_Name(status.state()), "HEALTH_")},
          {"reason", status.reason()},
          {"nis_mean", status.nis_mean()},
          {"nis_lower", status.nis_lower()},
          {"nis_upper", status.nis_upper()},
          {"rejected_share", status.rejected_share()}};
}

json StatsJson(const pb::StatsResponse& stats) {
  json stages = json::array();
  for (const auto& stage : stats.stages()) {
    stages.push_back({{"stage", stage.stage()},
                      {"count", stage.count()},
                      {"mean_ms", stage.mean_ms()},
                      {"max_ms", stage.max_ms()}});
  }
  return {{"applied", stats.applied_messages()},
          {"rejected", stats.rejected_messages()},
          {"duplicates", stats.duplicate_messages()},
          {"scans", stats.scans()},
          {"odometry", stats.odometry()},
          {"queue_depth", stats.queue_depth()},
          {"queue_capacity", stats.queue_capacity()},
          {"watchers", stats.watchers()},
          {"conflated", stats.conflated_updates()},
          {"landmarks", stats.landmarks()},
          {"matched", stats.matched_observations()},
          {"trajectory_revisions", stats.trajectory_revisions()},
          {"health", ConsistencyJson(stats.consistency())},
          {"stages", stages}};
}

json SessionJson(const pb::Session& session) {
  return {{"id", session.session_id()},
          {"owner", session.owner()},
          {"algorithm", ShortEnum(pb::Algorithm_Name(session.config().algorithm()), "ALGORITHM_")},
          {"mode", ShortEnum(pb::SessionMode_Name(session.mode()), "SESSION_MODE_")},
          {"robot_time", session.robot_time()},
          {"applied", session.applied_messages()},
          {"landmarks", session.landmarks()}};
}

json TrajectoryJson(const std::vector<pb::TimedPose>& poses, uint64_t from) {
  json rows = json::array();
  for (const auto& pose : poses) {
    rows.push_back({pose.robot_time(), pose.pose().x(), pose.pose().y(), pose.pose().theta(),
                    pose.robot_id()});
  }
  return {{"first_index", from}, {"poses", rows}};
}

void SendJson(common::ResponseWriter& response, const json& body, int status = 200) {
  response.Send(status, "application/json", body.dump());
}

void SendError(common::ResponseWriter& response, const grpc::Status& status) {
  SendJson(
      response,
      {{"error", status.error_message()}, {"grpc_code", static_cast<int>(status.error_code())}},
      HttpStatusOf(status));
}

// One server-sent event: "event: NAME\ndata: JSON\n\n" (the JSON has no newline).
std::string Event(const char* name, const json& data) {
  return std::string("event: ") + name + "\ndata: " + data.dump() + "\n\n";
}

}  // namespace

int HttpStatusOf(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::OK:
      return 200;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return 400;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return 503;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 504;
    default:
      return 500;
  }
}

WebGateway::WebGateway(WebGatewayOptions options)
    : options_(std::move(options)),
      own_channel_(MakeChannel(options_.server, options_.credentials)) {}

std::shared_ptr<grpc::Channel> WebGateway::ChannelFor(const std::string& token) {
  if (token.empty()) return own_channel_;
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto it = token_channels_.begin(); it != token_channels_.end(); ++it) {
    if (it->first == token) {
      token_channels_.splice(token_channels_.begin(), token_channels_, it);  // Most recent first.
      return it->second;
    }
  }
  ChannelCredentials credentials = options_.credentials;
  credentials.token = token;  // The person's identity instead of the gateway's.
  token_channels_.emplace_front(token, MakeChannel(options_.server, credentials));
  if (static_cast<int>(token_channels_.size()) > options_.max_token_channels) {
    token_channels_.pop_back();
  }
  return token_channels_.front().second;
}

void WebGateway::Handle(const common::Request& request, common::ResponseWriter& response) {
  if (request.method != "GET") {
    response.Send(405, "text/plain", "rsp-web serves GET requests only\n");
    return;
  }
  if (const WebAsset* asset = FindWebAsset(request.path == "/" ? "/index.html" : request.path)) {
    response.Send(200, std::string(asset->content_type), std::string(asset->content));
    return;
  }
  if (!common::IsHeaderToken(request.bearer_token)) {
    return SendJson(response, {{"error", "the bearer token holds characters a token cannot have"}},
                    400);
  }
  const auto channel = ChannelFor(request.bearer_token);
  if (request.path == "/api/sessions") {
    ListSessions(channel, response);
    return;
  }
  constexpr std::string_view kPrefix = "/api/sessions/";
  if (request.path.rfind(kPrefix, 0) == 0) {
    const std::string rest = request.path.substr(kPrefix.size());
    const size_t slash = rest.find('/');
    if (slash != std::string::npos && slash > 0) {
      SessionCall(rest.substr(0, slash), rest.substr(slash + 1), request, channel, response);
      return;
    }
  }
  response.Send(404, "text/plain", "no such page: " + request.path + "\n");
}

void WebGateway::ListSessions(const std::shared_ptr<grpc::Channel>& channel,
                              common::ResponseWriter& response) {
  SlamClient client(channel, kCallDeadline);
  pb::ListSessionsResponse list;
  if (const grpc::Status status = client.ListSessions(&list); !status.ok()) {
    return SendError(response, status);
  }
  json sessions = json::array();
  for (const auto& session : list.sessions()) {
    json entry = SessionJson(session);
    pb::StatsResponse stats;  // The health beside each: a failure leaves it out, not the list.
    if (client.GetStats(session.session_id(), &stats).ok()) {
      entry["health"] = ConsistencyJson(stats.consistency());
      entry["queue_depth"] = stats.queue_depth();
      entry["watchers"] = stats.watchers();
    }
    sessions.push_back(std::move(entry));
  }
  SendJson(response, {{"sessions", sessions}});
}

void WebGateway::SessionCall(const std::string& session_id, const std::string& what,
                             const common::Request& request,
                             const std::shared_ptr<grpc::Channel>& channel,
                             common::ResponseWriter& response) {
  SlamClient client(channel, kCallDeadline);
  if (what == "events") {
    StreamEvents(session_id, channel, response);
  } else if (what == "map") {
    pb::MapResponse map;
    const grpc::Status status = client.GetMap(session_id, &map);
    if (!status.ok()) return SendError(response, status);
    json landmarks = json::array();
    for (const auto& landmark : map.landmarks()) {
      landmarks.push_back(LandmarkJson(proto::FromProto(landmark)));
    }
    SendJson(response, {{"robot_time", map.robot_time()},
                        {"applied", map.applied_messages()},
                        {"pose", PoseJson(proto::FromProto(map.pose()))},
                        {"landmarks", landmarks}});
  } else if (what == "stats") {
    pb::StatsResponse stats;
    const grpc::Status status = client.GetStats(session_id, &stats);
    if (!status.ok()) return SendError(response, status);
    SendJson(response, StatsJson(stats));
  } else if (what == "trajectory" || what == "trajectory.tum") {
    uint64_t from = 0;
    if (const auto it = request.query.find("from"); it != request.query.end()) {
      char* end = nullptr;
      from = std::strtoull(it->second.c_str(), &end, 10);
      if (it->second.empty() || *end != '\0') {
        return SendJson(response, {{"error", "from must be a pose index"}}, 400);
      }
    }
    std::vector<pb::TimedPose> poses;
    const grpc::Status status = client.GetTrajectory(session_id, &poses, from);
    if (!status.ok()) return SendError(response, status);
    if (what == "trajectory") return SendJson(response, TrajectoryJson(poses, from));
    int robot = -1;
    if (const auto it = request.query.find("robot"); it != request.query.end()) {
      robot = std::atoi(it->second.c_str());
    }
    response.Send(200, "text/plain; charset=utf-8", TrajectoryToTum(poses, robot));
  } else if (what == "map.csv" || what == "map.geojson") {
    std::string file;
    const grpc::Status status = client.ExportMap(session_id, &file);
    if (!status.ok()) return SendError(response, status);
    pb::SavedMap map;
    if (const core::Status decoded = proto::DecodeMapFile(file, &map); !decoded.ok()) {
      return SendJson(response, {{"error", "the server sent a bad map file: " + decoded.message()}},
                      502);
    }
    if (what == "map.csv") {
      response.Send(200, "text/csv; charset=utf-8", MapToCsv(map));
    } else {
      response.Send(200, "application/geo+json", MapToGeoJson(map, std::nullopt));
    }
  } else {
    response.Send(404, "text/plain", "no such view of a session: " + what + "\n");
  }
}

void WebGateway::StreamEvents(const std::string& session_id,
                              const std::shared_ptr<grpc::Channel>& channel,
                              common::ResponseWriter& response) {
  // Access and existence first, while an HTTP status can still say so.
  SlamClient client(channel, kCallDeadline);
  pb::Session session;
  if (const grpc::Status status = client.GetSession(session_id, &session); !status.ok()) {
    return SendError(response, status);
  }
  if (!response.StartStream("text/event-stream")) return;
  if (!response.Write(Event("session", SessionJson(session)))) return;

  MapWatcher watcher(channel, session_id, options_.max_pose_rate_hz);
  // Through a restart of the server: the page gets the new stream's snapshot as a whole map.
  watcher.ReconnectFor(std::chrono::minutes(10));
  watcher.LimitUpdateRate(options_.max_update_rate_hz);
  std::mutex mutex;
  std::condition_variable stop;
  bool stopping = false;
  // Stats at a steady rate, which also finds a browser that has gone while the session is idle.
  std::thread stats_thread([&] {
    std::unique_lock<std::mutex> lock(mutex);
    while (!stop.wait_for(lock, options_.stats_interval, [&] { return stopping; })) {
      lock.unlock();
      pb::StatsResponse stats;
      const bool read = client.GetStats(session_id, &stats).ok();
      const bool written = !read || response.Write(Event("stats", StatsJson(stats)));
      lock.lock();
      if (!written) {
        watcher.Cancel();
        return;
      }
    }
  });

  std::set<int64_t> shown;  // The landmarks the page has, to tell when it needs the whole map.
  const grpc::Status status = watcher.Run([&](const pb::Update& update, const WatchedMap& map) {
    json landmarks = json::array(), removed = json::array();
    for (const int64_t id : update.removed_landmarks()) {
      if (shown.erase(id)) removed.push_back(id);
    }
    for (const auto& landmark : update.landmarks()) {
      const auto it = map.landmarks.find(landmark.id());
      if (it == map.landmarks.end()) continue;
      shown.insert(landmark.id());
      landmarks.push_back(LandmarkJson(it->second));
    }
    // A snapshot (also one sent in pieces, whose last piece is not marked): the whole map.
    const bool whole = update.snapshot() || shown.size() != map.landmarks.size();
    if (whole) {
      landmarks = json::array();
      removed = json::array();
      shown.clear();
      for (const auto& [id, landmark] : map.landmarks) {
        shown.insert(id);
        landmarks.push_back(LandmarkJson(landmark));
      }
    }
    json event = {{"t", update.robot_time()},
                  {"applied", update.applied_messages()},
                  {"snapshot", whole},
                  {"pose", PoseJson(map.pose)},
                  {"robot", update.robot_id()},  // Whose pose (a team session's robots).
                  {"landmarks", landmarks},
                  {"removed", removed},
                  {"conflated", update.conflated_updates()},
                  {"final", update.final()}};
    if (update.has_trajectory_revised_from()) {
      event["revised_from"] = update.trajectory_revised_from();
    }
    if (update.has_consistency()) event["health"] = ConsistencyJson(update.consistency());
    if (update.robots_size() > 0) {  // A team's other robots (a snapshot, a merged update).
      json robots = json::array();
      for (const auto& robot : update.robots()) {
        json pose = PoseJson(proto::FromProto(robot.pose()));
        pose["robot"] = robot.robot_id();
        pose["own_frame"] = robot.own_frame();
        robots.push_back(pose);
      }
      event["robots"] = robots;
    }
    if (!response.Write(Event("update", event))) watcher.Cancel();
  });
  {
    std::lock_guard<std::mutex> lock(mutex);
    stopping = true;
  }
  stop.notify_all();
  stats_thread.join();
  response.Write(Event("end", {{"grpc_code", static_cast<int>(status.error_code())},
                               {"message", status.error_message()}}));
}

}  // namespace rsp::clients
