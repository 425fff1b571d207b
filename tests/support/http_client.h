#ifndef RSP_TESTS_SUPPORT_HTTP_CLIENT_H_
#define RSP_TESTS_SUPPORT_HTTP_CLIENT_H_

#include <chrono>
#include <string>
#include <vector>

// A blocking HTTP/1.1 client on Boost.Beast for tests of rsp-web and rsp-server's /metrics.
namespace rsp::testing {

struct HttpResponse {
  int status = 0;  // 0: no response (connection refused, timeout).
  std::string content_type;
  std::string body;
};

// GET (or `method`) 127.0.0.1:port + target, with "Authorization: Bearer token" when given.
HttpResponse HttpRequest(int port, const std::string& target, const std::string& token = "",
                         const std::string& method = "GET", const std::string& body = "");

struct ServerSentEvent {
  std::string name;  // "event:"; "message" without one.
  std::string data;
};

// Reads a server-sent-event stream from GET target until `count` events arrived, the stream
// ended or `timeout` passed. `status` gets the HTTP status.
std::vector<ServerSentEvent> ReadEvents(int port, const std::string& target, size_t count,
                                        std::chrono::milliseconds timeout, int* status,
                                        const std::string& token = "");

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_HTTP_CLIENT_H_
