#ifndef RSP_CLIENTS_WEB_WEB_GATEWAY_H_
#define RSP_CLIENTS_WEB_WEB_GATEWAY_H_

#include <chrono>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "clients/lib/channel_security.h"
#include "common/http/http_server.h"

// rsp-web's HTTP side: the viewer's page and assets, and a JSON and server-sent-events view of
// rsp-server for it, as a gRPC client of the server.
//
//   GET /                                  the page (clients/web/assets), then /app.js, /style.css
//   GET /api/sessions                      ListSessions with each session's health
//   GET /api/sessions/ID/map               GetMap
//   GET /api/sessions/ID/stats             GetStats
//   GET /api/sessions/ID/trajectory?from=K GetTrajectory from index K on
//   GET /api/sessions/ID/events            Watch as server-sent events: "update" (a snapshot
//                                          first, then deltas), "stats" every stats_interval,
//                                          "end" with the call's status
//   GET /api/sessions/ID/trajectory.tum    the trajectory as a TUM file (?robot=N: one robot's)
//   GET /api/sessions/ID/map.csv           the confirmed map (ExportMap) as CSV
//   GET /api/sessions/ID/map.geojson       ... as GeoJSON in the map's metres
//
// Who sees what is the server's decision, never the gateway's: a request's bearer token (the
// person's, typed into the page) goes on every gRPC call made for it; without one, the call
// carries the gateway's own credentials (its client certificate, or its own token). The
// server's UNAUTHENTICATED and PERMISSION_DENIED come back as 401 and 403, and ListSessions
// returns only the sessions the caller may watch.
namespace rsp::clients {

struct WebGatewayOptions {
  std::string server;  // rsp-server, HOST:PORT.
  // The gateway's own: the transport (TLS, client certificate) for every call, and the
  // identity of calls that come without a person's token.
  ChannelCredentials credentials;
  std::chrono::milliseconds stats_interval{1000};
  double max_pose_rate_hz = 30.0;    // Watch's thinning of pose-only updates, for a browser.
  double max_update_rate_hz = 30.0;  // Updates per second of wall time: a page draws at 30 Hz.
  int max_token_channels = 32;       // Channels kept for persons' tokens (least recent dropped).
};

class WebGateway {
 public:
  explicit WebGateway(WebGatewayOptions options);

  // An common::Handler: answers one request (streams for /events until the browser goes or the
  // session ends).
  void Handle(const common::Request& request, common::ResponseWriter& response);

 private:
  std::shared_ptr<grpc::Channel> ChannelFor(const std::string& token);
  void ListSessions(const std::shared_ptr<grpc::Channel>& channel,
                    common::ResponseWriter& response);
  void SessionCall(const std::string& session_id, const std::string& what,
                   const common::Request& request, const std::shared_ptr<grpc::Channel>& channel,
                   common::ResponseWriter& response);
  void StreamEvents(const std::string& session_id, const std::shared_ptr<grpc::Channel>& channel,
                    common::ResponseWriter& response);

  const WebGatewayOptions options_;
  const std::shared_ptr<grpc::Channel> own_channel_;
  std::mutex mutex_;  // Guards token_channels_.
  std::list<std::pair<std::string, std::shared_ptr<grpc::Channel>>> token_channels_;
};

// The HTTP status a gRPC status comes back as: 401, 403, 404, 400, 503, 504 or 500.
int HttpStatusOf(const grpc::Status& status);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_WEB_WEB_GATEWAY_H_
