#include "common/http/http_server.h"

#include <gtest/gtest.h>

#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <thread>

#include "tests/support/http_client.h"
#include "tests/support/test_deadlines.h"

namespace rsp::common {
namespace {

using testing::HttpRequest;
namespace asio = boost::asio;
using asio::ip::tcp;

// A connection from `from` (any 127/8 address is this machine's loopback).
tcp::socket ConnectFrom(asio::io_context& io, const std::string& from, int port) {
  tcp::socket socket(io);
  socket.open(tcp::v4());
  socket.bind({asio::ip::make_address(from), 0});
  socket.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
  return socket;
}

// What the server answers to `request` sent whole, up to its first line.
std::string StatusLine(int port, const std::string& request) {
  asio::io_context io;
  tcp::socket socket = ConnectFrom(io, "127.0.0.1", port);
  asio::write(socket, asio::buffer(request));
  std::string reply;
  boost::system::error_code error;
  std::array<char, 512> chunk;
  while (reply.find("\r\n") == std::string::npos && !error) {
    reply.append(chunk.data(), socket.read_some(asio::buffer(chunk), error));
  }
  return reply.substr(0, reply.find("\r\n"));
}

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
  HttpServerOptions taken;
  taken.listen = "127.0.0.1:" + std::to_string(server->port());
  EXPECT_FALSE(HttpServer::Start(taken, {}, &other).ok());
  HttpServerOptions no_port;
  no_port.listen = "no-port";
  EXPECT_EQ(HttpServer::Start(no_port, {}, &other).code(), core::StatusCode::kInvalidArgument);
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

TEST(HttpServerTest, ServesOthersWhilePeersTrickleTheirHeadersAndCutsTheTricklers) {
  HttpServerOptions options;
  options.max_connections = 16;
  options.max_connections_per_peer = 4;
  options.request_timeout_seconds = 1;
  const auto server = EchoServer(options);
  // Slowloris from 127.0.0.2: twelve connections, each sending a header byte every 50 ms
  // until the server has answered it.
  asio::io_context io;
  std::vector<tcp::socket> slow;
  for (int k = 0; k < 12; ++k) slow.push_back(ConnectFrom(io, "127.0.0.2", server->port()));
  // Another address is served at once, however long the trickle goes on.
  int served = 0;
  std::thread other([&] { served = HttpRequest(server->port(), "/").status; });
  const std::string head = "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ";
  std::vector<std::string> replies(slow.size());
  const auto answered = [&](size_t k) { return replies[k].find("\r\n") != std::string::npos; };
  size_t at = 0;
  const bool all_answered = testing::WaitFor(
      [&] {
        bool all = true;
        for (size_t k = 0; k < slow.size(); ++k) {
          boost::system::error_code error;
          std::array<char, 512> chunk;
          if (!answered(k) && slow[k].available(error) > 0) {
            replies[k].append(chunk.data(), slow[k].read_some(asio::buffer(chunk), error));
          }
          if (!answered(k)) {
            slow[k].write_some(asio::buffer(&head[std::min(at, head.size() - 1)], 1), error);
          }
          all = all && answered(k);
        }
        ++at;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        return all;
      },
      std::chrono::seconds(5));
  other.join();
  EXPECT_EQ(served, 200);
  EXPECT_TRUE(all_answered) << "a trickling connection was still held after 5 s";
  // Each trickler ends: refused beyond its address's bound, or 408 once its time is up.
  int busy = 0, timed_out = 0;
  for (const std::string& reply : replies) {
    busy += reply.rfind("HTTP/1.1 503", 0) == 0;
    timed_out += reply.rfind("HTTP/1.1 408", 0) == 0;
  }
  EXPECT_EQ(busy, 8);
  EXPECT_EQ(timed_out, 4);
}

TEST(HttpServerTest, AnswersOnlyForItsOwnHostNames) {
  HttpServerOptions options;
  options.allowed_hosts = {"Viewer.lan"};
  const auto server = EchoServer(options);
  const auto get = [&](const std::string& host) {
    return StatusLine(server->port(), "GET / HTTP/1.1\r\nHost: " + host + "\r\n\r\n");
  };
  EXPECT_EQ(get("127.0.0.1:8080"), "HTTP/1.1 200 OK");
  EXPECT_EQ(get("localhost"), "HTTP/1.1 200 OK");
  EXPECT_EQ(get("[::1]:8080"), "HTTP/1.1 200 OK");
  EXPECT_EQ(get("viewer.LAN:80"), "HTTP/1.1 200 OK");
  EXPECT_EQ(get("attacker.example:8080"), "HTTP/1.1 421 Misdirected Request");
  EXPECT_EQ(StatusLine(server->port(), "GET / HTTP/1.0\r\n\r\n"), "HTTP/1.1 200 OK");

  EXPECT_TRUE(IsServedHost("10.1.2.3:9", {}));
  EXPECT_FALSE(IsServedHost("localhost.attacker.example", {}));
  EXPECT_FALSE(IsServedHost("[::1", {}));
  EXPECT_FALSE(IsServedHost(":80", {}));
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
  const std::string request = "GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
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
