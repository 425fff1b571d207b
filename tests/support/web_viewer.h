#ifndef RSP_TESTS_SUPPORT_WEB_VIEWER_H_
#define RSP_TESTS_SUPPORT_WEB_VIEWER_H_

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "clients/web/web_gateway.h"

namespace rsp::testing {

// rsp-web in process: its gateway on a loopback HTTP port in front of a server.
class WebViewer {
 public:
  // max_update_rate_hz: the page's updates per second (rsp-web's 30; 0: every update).
  explicit WebViewer(const std::string& server, clients::ChannelCredentials credentials = {},
                     double max_update_rate_hz = 30.0) {
    clients::WebGatewayOptions options;
    options.server = server;
    options.max_update_rate_hz = max_update_rate_hz;
    options.credentials = std::move(credentials);
    options.stats_interval = std::chrono::milliseconds(200);
    gateway_ = std::make_unique<clients::WebGateway>(options);
    const core::Status started = common::HttpServer::Start(
        {"127.0.0.1:0"},
        [this](const common::Request& request, common::ResponseWriter& response) {
          gateway_->Handle(request, response);
        },
        &http_);
    EXPECT_TRUE(started.ok()) << started.message();
  }
  int port() const { return http_->port(); }
  std::string url(const std::string& path = "/") const {
    return "http://127.0.0.1:" + std::to_string(port()) + path;
  }

 private:
  std::unique_ptr<clients::WebGateway> gateway_;
  std::unique_ptr<common::HttpServer> http_;  // Stopped first: no request outlives the gateway.
};

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_WEB_VIEWER_H_
