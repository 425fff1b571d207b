#ifndef RSP_COMMON_HTTP_HTTP_SERVER_H_
#define RSP_COMMON_HTTP_HTTP_SERVER_H_

#include <sys/socket.h>

#include <atomic>
#include <boost/asio/buffer.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/system/system_error.hpp>
#include <chrono>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "common/http/busy_refusals.h"
#include "core/common/status.h"

// A small HTTP/1.1 server on Boost.Beast for rsp-server's /metrics and rsp-web: one thread per
// connection with blocking reads and writes (a viewer has a handful of connections, and a
// streamed response blocks on its data source anyway), a bound on connections, and
// close-delimited streams for server-sent events.
namespace rsp::common {

struct Request {
  std::string method;  // "GET", "POST", ...
  std::string path;    // Decoded, without the query.
  std::map<std::string, std::string> query;
  std::string bearer_token;  // From "Authorization: Bearer TOKEN"; empty without one.
  std::string body;
};

// A connected socket as Beast's and Asio's synchronous calls want it, whose reads and writes
// fail after `timeout` of waiting (SO_RCVTIMEO, SO_SNDTIMEO, with EAGAIN), so that an idle
// keep-alive link or a peer that stopped reading frees its thread. Asio's own blocking socket
// calls would wait on: they poll again when the kernel times out. Reads can also have a
// deadline for all of them together (a request that trickles in). Does not own the socket.
class TimedSocket {
 public:
  using Deadline = std::optional<std::chrono::steady_clock::time_point>;

  TimedSocket(int fd, std::chrono::milliseconds timeout);
  // Reads fail with timed_out once `deadline` has passed, however much each one moved.
  void SetReadDeadline(Deadline deadline) { read_deadline_ = deadline; }

  template <typename Buffers>
  size_t read_some(const Buffers& buffers, boost::system::error_code& error) {
    const boost::asio::mutable_buffer buffer = First<boost::asio::mutable_buffer>(buffers);
    if (buffer.size() == 0) return Nothing(error);
    if (read_deadline_ && !WaitReadable(error)) return 0;
    return Result(::recv(fd_, buffer.data(), buffer.size(), 0), error);
  }
  template <typename Buffers>
  size_t write_some(const Buffers& buffers, boost::system::error_code& error) {
    const boost::asio::const_buffer buffer = First<boost::asio::const_buffer>(buffers);
    if (buffer.size() == 0) return Nothing(error);
    return Result(::send(fd_, buffer.data(), buffer.size(), MSG_NOSIGNAL), error);
  }
  // The throwing forms the stream concepts also ask for.
  template <typename Buffers>
  size_t read_some(const Buffers& buffers) {
    return OrThrow([&](boost::system::error_code& error) { return read_some(buffers, error); });
  }
  template <typename Buffers>
  size_t write_some(const Buffers& buffers) {
    return OrThrow([&](boost::system::error_code& error) { return write_some(buffers, error); });
  }

 private:
  // One buffer at a time, the first non-empty one (Asio's loops call again for the rest).
  template <typename Buffer, typename Buffers>
  static Buffer First(const Buffers& buffers) {
    for (auto it = boost::asio::buffer_sequence_begin(buffers);
         it != boost::asio::buffer_sequence_end(buffers); ++it) {
      const Buffer buffer(*it);
      if (buffer.size() > 0) return buffer;
    }
    return Buffer();
  }
  // recv/send's result as Asio reports it: bytes, EOF for 0, errno for -1.
  static size_t Result(ssize_t n, boost::system::error_code& error);
  // Waits for data until the read deadline; false (timed_out) when it passed first.
  bool WaitReadable(boost::system::error_code& error) const;
  static size_t Nothing(boost::system::error_code& error) {  // Nothing asked, nothing moved.
    error = {};
    return 0;
  }
  template <typename Call>
  static size_t OrThrow(const Call& call) {
    boost::system::error_code error;
    const size_t n = call(error);
    if (error) throw boost::system::system_error(error);
    return n;
  }

  const int fd_;
  Deadline read_deadline_;
};

// The reply to one request: either Send() once, or StartStream() and then Write() until it
// fails. Write() is safe from several threads at once (an event stream's producers).
class ResponseWriter {
 public:
  explicit ResponseWriter(TimedSocket* socket) : socket_(socket) {}

  void Send(int status, const std::string& content_type, std::string body);
  // Headers for a body of unknown length that ends when the connection closes.
  bool StartStream(const std::string& content_type);
  bool Write(std::string_view data);  // False once the peer has gone (or a write timed out).

  bool sent() const { return sent_; }
  bool streaming() const { return streaming_; }

 private:
  TimedSocket* socket_;
  std::mutex mutex_;
  bool sent_ = false;
  bool streaming_ = false;
  bool failed_ = false;
};

using Handler = std::function<void(const Request& request, ResponseWriter& response)>;

struct HttpServerOptions {
  std::string listen = "127.0.0.1:0";  // HOST:PORT; port 0 picks a free one.
  int max_connections = 64;            // Beyond: 503 and close.
  int max_connections_per_peer = 8;    // From one address; beyond: 503 and close.
  size_t max_body_bytes = 64 << 10;    // Larger requests: 413.
  int io_timeout_seconds = 30;         // A stuck write ends the link.
  // A request (line, headers and body) must arrive whole within this of the server starting
  // to wait for it, else 408 and close: a peer trickling a header byte at a time (slowloris)
  // holds a connection this long at most. Also how long an idle keep-alive link is kept.
  int request_timeout_seconds = 10;
  // Host header names served besides localhost, IP literals and the listen address's own
  // name; any other gets 421 (a page of another site reaching a loopback server through DNS
  // rebinding).
  std::vector<std::string> allowed_hosts = {};
};

class HttpServer {
 public:
  // Binds and starts accepting; `handler` runs on the connections' threads.
  static core::Status Start(const HttpServerOptions& options, Handler handler,
                            std::unique_ptr<HttpServer>* server);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  int port() const { return port_; }
  // Stops accepting, cuts every connection (streams' writes then fail) and joins the threads.
  void Stop();

 private:
  struct Connection {
    boost::asio::ip::tcp::socket socket;
    std::string peer;  // The remote address, without its port.
    std::thread thread;
    std::atomic<bool> done{false};
  };

  HttpServer(HttpServerOptions options, Handler handler);
  void AcceptLoop();
  void Serve(Connection* connection);
  void ReapFinished();  // Under mutex_.

  const HttpServerOptions options_;
  std::vector<std::string> host_names_;  // What a Host header may name (IsServedHost).
  const Handler handler_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  int port_ = 0;
  std::thread accept_thread_;
  BusyRefusals refusals_;
  std::atomic<bool> stopping_{false};
  std::mutex mutex_;  // Guards connections_.
  std::list<std::unique_ptr<Connection>> connections_;
};

// Whether a Host header value ("name", "name:port", "[v6]:port") is one this server answers:
// an IP literal, localhost, or one of `names` (lower case), compared without case.
bool IsServedHost(std::string_view host, const std::vector<std::string>& names);

// "%41%42" -> "AB", '+' -> ' ' (form and query encoding); false for a malformed escape.
bool PercentDecode(std::string_view text, std::string* decoded);

}  // namespace rsp::common

#endif  // RSP_COMMON_HTTP_HTTP_SERVER_H_
