// rsp-web: a viewer for rsp-server's sessions in any browser. An HTTP server (Boost.Beast) that
// is a gRPC client of rsp-server; see clients/web/web_gateway.h for what it serves.
#include <csignal>
#include <iostream>
#include <string>

#include "clients/web/web_gateway.h"
#include "common/command_line.h"
#include "common/transport_security.h"
#include "proto/conversion.h"

int main(int argc, char** argv) {
  rsp::clients::WebGatewayOptions options;
  rsp::common::HttpServerOptions http;
  http.listen = "127.0.0.1:8080";
  std::string port_file;
  int stats_interval_ms = 1000;
  bool insecure_http = false;
  CLI::App app(
      "Serves a live viewer of rsp-server's sessions (map, robot, trajectory, health, rates, "
      "stage times) to browsers, and their trajectories and maps as TUM, CSV and GeoJSON. "
      "What a person sees is what the server lets their token (typed into the page) watch; "
      "without one, what this viewer's own credentials may watch.",
      "rsp-web");
  app.add_option("--server", options.server, "rsp-server address")
      ->required()
      ->check(rsp::common::kHostPort);
  app.add_option("--listen", http.listen, "HTTP address for browsers (port 0 picks one)")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  app.add_option("--port-file", port_file, "write the chosen HTTP port to FILE once listening");
  app.add_option("--stats-interval-ms", stats_interval_ms, "how often a live page gets GetStats")
      ->check(CLI::Range(100, 60000))
      ->capture_default_str();
  app.add_option("--pose-rate", options.max_pose_rate_hz,
                 "pose-only updates per second of robot time a page gets (0: every step)")
      ->check(rsp::common::kNonNegative)
      ->capture_default_str();
  app.add_option("--update-rate", options.max_update_rate_hz,
                 "updates per second of wall time a page gets, each with every change since "
                 "the last (0: no limit)")
      ->check(CLI::Range(0.0, rsp::proto::kMaxWatchUpdateRateHz))
      ->capture_default_str();
  app.add_option("--max-connections", http.max_connections, "browser connections at once")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_option("--allowed-host", http.allowed_hosts,
                 "a Host name the viewer answers for (repeatable; localhost, IP literals and the "
                 "--listen host always are): a page reaching it under another name, as DNS "
                 "rebinding does, gets 421");
  app.add_option("--max-connections-per-peer", http.max_connections_per_peer,
                 "browser connections from one address at once")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  app.add_flag("--insecure-http", insecure_http,
               "allow --listen off loopback: tokens then cross the network in plaintext (put a "
               "TLS-terminating proxy in front)");
  rsp::clients::ChannelSecurity security;
  rsp::clients::AddChannelSecurityFlags(&app, &security);
  if (const int exit_code = rsp::common::ParseCommandLine(&app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  if (!insecure_http && !rsp::common::IsLoopback(http.listen)) {
    std::cerr << "rsp-web: --listen " << http.listen
              << " is not loopback: the page's tokens would travel in plaintext; use "
                 "--insecure-http behind a TLS proxy\n";
    return 2;
  }
  if (const auto loaded =
          rsp::clients::LoadChannelCredentials(security, {options.server}, &options.credentials);
      !loaded.ok()) {
    std::cerr << "rsp-web: " << loaded.message() << "\n";
    return 2;
  }
  options.stats_interval = std::chrono::milliseconds(stats_interval_ms);

  const sigset_t signals = rsp::common::BlockStopSignals();

  rsp::clients::WebGateway gateway(options);
  std::unique_ptr<rsp::common::HttpServer> server;
  const rsp::core::Status started = rsp::common::HttpServer::Start(
      http,
      [&gateway](const rsp::common::Request& request, rsp::common::ResponseWriter& response) {
        gateway.Handle(request, response);
      },
      &server);
  if (!started.ok()) {
    std::cerr << "rsp-web: " << started.message() << "\n";
    return 1;
  }
  const std::string host = http.listen.substr(0, http.listen.rfind(':'));
  std::cout << "rsp-web: viewer on http://" << host << ":" << server->port() << "/ for "
            << options.server << "\n"
            << std::flush;
  if (!port_file.empty() && !rsp::common::WritePortFile(port_file, server->port())) {
    std::cerr << "rsp-web: cannot write --port-file " << port_file << "\n";
    return 1;
  }
  rsp::common::WaitForStopSignal(signals);
  server->Stop();
  return 0;
}
