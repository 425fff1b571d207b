#include "tests/support/http_client.h"

#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>
#include <cerrno>

namespace rsp::testing {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
using asio::ip::tcp;

namespace {

bool Connect(int port, tcp::socket* socket, std::chrono::milliseconds timeout) {
  beast::error_code error;
  socket->connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)}, error);
  if (error) return false;
  timeval tv{};
  tv.tv_sec = timeout.count() / 1000;
  tv.tv_usec = (timeout.count() % 1000) * 1000;
  setsockopt(socket->native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  return true;
}

http::request<http::string_body> MakeRequest(const std::string& method, const std::string& target,
                                             const std::string& token, const std::string& body) {
  http::request<http::string_body> request{http::string_to_verb(method), target, 11};
  request.set(http::field::host, "127.0.0.1");
  if (!token.empty()) request.set(http::field::authorization, "Bearer " + token);
  request.body() = body;
  request.prepare_payload();
  return request;
}

}  // namespace

HttpResponse HttpRequest(int port, const std::string& target, const std::string& token,
                         const std::string& method, const std::string& body) {
  asio::io_context io;
  tcp::socket socket(io);
  HttpResponse result;
  if (!Connect(port, &socket, std::chrono::seconds(30))) return result;
  beast::error_code error;
  http::write(socket, MakeRequest(method, target, token, body), error);
  if (error) return result;
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(256 << 20);
  http::read(socket, buffer, parser, error);
  if (error) return result;
  const auto& response = parser.get();
  result.status = static_cast<int>(response.result_int());
  result.content_type = std::string(response[http::field::content_type]);
  result.body = response.body();
  return result;
}

std::vector<ServerSentEvent> ReadEvents(int port, const std::string& target, size_t count,
                                        std::chrono::milliseconds timeout, int* status,
                                        const std::string& token) {
  std::vector<ServerSentEvent> events;
  *status = 0;
  asio::io_context io;
  tcp::socket socket(io);
  if (!Connect(port, &socket, std::chrono::seconds(10))) return events;
  beast::error_code error;
  http::write(socket, MakeRequest("GET", target, token, ""), error);
  if (error) return events;
  // The header with Beast; the close-delimited body by hand, as it comes.
  beast::flat_buffer buffer;
  http::response_parser<http::empty_body> header;
  http::read_header(socket, buffer, header, error);
  if (error) return events;
  *status = static_cast<int>(header.get().result_int());
  timeval poll{0, 200 * 1000};  // From here reads wake up to check the deadline.
  setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &poll, sizeof(poll));
  std::string text = beast::buffers_to_string(buffer.data());
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    for (size_t end; events.size() < count && (end = text.find("\n\n")) != std::string::npos;) {
      ServerSentEvent event{"message", ""};
      size_t line_start = 0;
      const std::string block = text.substr(0, end);
      text.erase(0, end + 2);
      while (line_start <= block.size()) {
        size_t line_end = block.find('\n', line_start);
        if (line_end == std::string::npos) line_end = block.size();
        const std::string line = block.substr(line_start, line_end - line_start);
        if (line.rfind("event: ", 0) == 0) event.name = line.substr(7);
        if (line.rfind("data: ", 0) == 0) event.data += line.substr(6);
        line_start = line_end + 1;
      }
      events.push_back(event);
    }
    if (events.size() >= count || std::chrono::steady_clock::now() > deadline) break;
    // recv itself: Asio's blocking read would poll on past SO_RCVTIMEO.
    char chunk[16384];
    const ssize_t read = ::recv(socket.native_handle(), chunk, sizeof(chunk), 0);
    if (read < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
    if (read <= 0) break;
    text.append(chunk, static_cast<size_t>(read));
  }
  return events;
}

}  // namespace rsp::testing
