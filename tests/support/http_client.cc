#include "tests/support/http_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>

#include "common/http/http_server.h"

namespace rsp::testing {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using asio::ip::tcp;
using rsp::common::TimedSocket;

namespace {

bool Connect(int port, tcp::socket* socket) {
  beast::error_code error;
  socket->connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)}, error);
  return !error;
}

bhttp::request<bhttp::string_body> MakeRequest(const std::string& method, const std::string& target,
                                               const std::string& token, const std::string& body) {
  bhttp::request<bhttp::string_body> request{bhttp::string_to_verb(method), target, 11};
  request.set(bhttp::field::host, "127.0.0.1");
  if (!token.empty()) request.set(bhttp::field::authorization, "Bearer " + token);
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
  if (!Connect(port, &socket)) return result;
  TimedSocket link(socket.native_handle(), std::chrono::seconds(30));
  beast::error_code error;
  bhttp::write(link, MakeRequest(method, target, token, body), error);
  if (error) return result;
  beast::flat_buffer buffer;
  bhttp::response_parser<bhttp::string_body> parser;
  parser.body_limit(256 << 20);
  bhttp::read(link, buffer, parser, error);
  if (error) return result;
  const auto& response = parser.get();
  result.status = static_cast<int>(response.result_int());
  result.content_type = std::string(response[bhttp::field::content_type]);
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
  if (!Connect(port, &socket)) return events;
  beast::error_code error;
  {
    TimedSocket link(socket.native_handle(), std::chrono::seconds(10));
    bhttp::write(link, MakeRequest("GET", target, token, ""), error);
  }
  if (error) return events;
  // The header with Beast; the close-delimited body by hand, as it comes, reads waking every
  // 200 ms to check the deadline.
  TimedSocket link(socket.native_handle(), std::chrono::milliseconds(200));
  beast::flat_buffer buffer;
  bhttp::response_parser<bhttp::empty_body> header;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  do {
    bhttp::read_header(link, buffer, header, error);
  } while (error == asio::error::would_block && std::chrono::steady_clock::now() < deadline);
  if (error) return events;
  *status = static_cast<int>(header.get().result_int());
  std::string text = beast::buffers_to_string(buffer.data());
  for (;;) {
    for (size_t end; events.size() < count && (end = text.find("\n\n")) != std::string::npos;) {
      ServerSentEvent event{"message", ""};
      const std::string block = text.substr(0, end);
      text.erase(0, end + 2);
      for (size_t line_start = 0; line_start <= block.size();) {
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
    char chunk[16384];
    const size_t read = link.read_some(asio::buffer(chunk), error);
    if (error == asio::error::would_block || error == asio::error::interrupted) continue;
    if (error) break;
    text.append(chunk, read);
  }
  return events;
}

}  // namespace rsp::testing
