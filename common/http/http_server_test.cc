#include "common/http/http_server.h"

#include <gtest/gtest.h>

#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <thread>

#include "tests/support/http_client.h"

namespace rsp::common {
namespace {

using testing::HttpRequest;

TEST(PercentDecodeTest, DecodesEscapesAndPlusAndRefusesBrokenOnes) {
  std::string decoded;
  EXPECT_TRUE(PercentDecode("a%20b+c%2Fd", &decoded));
  EXPECT_EQ(decoded, "a b c/d");
  EXPECT_FALSE(PercentDecode("%4", &decoded));
  EXPECT_FALSE(PercentDecode("%zz", &decoded));
  EXPECT_FALSE(PercentDecode("abc%", &decoded));
}

// A server whose handler echoes what it parsed.
std::unique_ptr<HttpServer> EchoServer(HttpServerOptions options = {}) {
  std::unique_ptr<HttpServer> server;
  const core::Status status = HttpServer::Start(
      options,
      [](const Request& request, ResponseWriter& response) {
        std::string text = request.method + " " + request.path + " token=" + request.bearer_token;
        for (const auto& [key, value] : request.query) text += " " + key + "=" + value;
        response.Send(200, "text/plain", text + " body=" + std::to_string(request.body.size()));
      },
      &server);
  EXPECT_TRUE(status.ok()) << status.message();
  return server;
}

TEST(HttpServerTest, ParsesPathQueryAndBearerToken) {
  const auto server = EchoServer();
  const auto response = HttpRequest(server->port(), "/a%20b/c?x=1&name=two+words&bad=%zz", "tok");
  EXPECT_EQ(response.status, 200);
  EXPECT_EQ(response.body, "GET /a b/c token=tok name=two words x=1 body=0");
}

TEST(HttpServerTest, RefusesOversizedBodiesAndListenAddressesItCannotUse) {
  HttpServerOptions options;
  options.max_body_bytes = 1000;
  const auto server = EchoServer(options);
  EXPECT_EQ(HttpRequest(server->port(), "/", "", "POST", std::string(999, 'x')).status, 200);
  EXPECT_EQ(HttpRequest(server->port(), "/", "", "POST", std::string(1001, 'x')).status, 413);

  std::unique_ptr<HttpServer> other;
  EXPECT_FALSE(HttpServer::Start({"127.0.0.1:" + std::to_string(server->port())}, {}, &other).ok());
  EXPECT_EQ(HttpServer::Start({"no-port"}, {}, &other).code(), core::StatusCode::kInvalidArgument);
}

TEST(HttpServerTest, AnswersBusyBeyondItsConnectionBound) {
  HttpServerOptions options;
  options.max_connections = 2;
  const auto server = EchoServer(options);
  boost::asio::io_context io;
  std::vector<boost::asio::ip::tcp::socket> idle;
  for (int k = 0; k < 2; ++k) {  // Connected, sending nothing: each holds a connection.
    idle.emplace_back(io);
    idle.back().connect(
        {boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(server->port())});
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(HttpRequest(server->port(), "/").status, 503);
  idle.clear();  // Closed: the server reaps them at its next accept.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(HttpRequest(server->port(), "/").status, 200);
}

TEST(HttpServerTest, StopEndsStreamsThatWouldRunForever) {
  std::atomic<int> writes{0};
  std::atomic<bool> ended{false};
  std::unique_ptr<HttpServer> server;
  ASSERT_TRUE(HttpServer::Start(
                  {},
                  [&](const Request&, ResponseWriter& response) {
                    response.StartStream("text/event-stream");
                    while (response.Write("data: tick\n\n")) {
                      ++writes;
                      std::this_thread::sleep_for(std::chrono::milliseconds(5));
                    }
                    ended = true;
                  },
                  &server)
                  .ok());
  // A browser that stays: connected, reading nothing more after the first bytes.
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket browser(io);
  browser.connect(
      {boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(server->port())});
  const std::string request = "GET /events HTTP/1.1\r\nHost: x\r\n\r\n";
  boost::asio::write(browser, boost::asio::buffer(request));
  char first[12] = {};
  boost::asio::read(browser, boost::asio::buffer(first));
  EXPECT_EQ(std::string(first, 12), "HTTP/1.1 200");
  while (writes < 3) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  EXPECT_FALSE(ended);
  server->Stop();  // Joins every connection: returns only once the handler saw its write fail.
  EXPECT_TRUE(ended);
  EXPECT_GE(writes, 3);
}

}  // namespace
}  // namespace rsp::common
