#include "common/http/http_server.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <boost/asio/connect.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>
#include <cctype>
#include <chrono>

namespace rsp::common {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using asio::ip::tcp;

namespace {

void ParseQuery(std::string_view query, std::map<std::string, std::string>* parsed) {
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    const size_t eq = pair.find('=');
    std::string key, value;
    if (!PercentDecode(pair.substr(0, eq), &key)) continue;
    if (eq != std::string_view::npos && !PercentDecode(pair.substr(eq + 1), &value)) continue;
    if (!key.empty()) (*parsed)[key] = value;
  }
}

}  // namespace

TimedSocket::TimedSocket(int fd, std::chrono::milliseconds timeout) : fd_(fd) {
  timeval limit{};
  limit.tv_sec = timeout.count() / 1000;
  limit.tv_usec = (timeout.count() % 1000) * 1000;
  setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &limit, sizeof(limit));
  setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &limit, sizeof(limit));
}

size_t TimedSocket::Result(ssize_t n, boost::system::error_code& error) {
  error = {};
  if (n == 0) error = asio::error::eof;
  if (n < 0) error = boost::system::error_code(errno, boost::system::system_category());
  return n > 0 ? static_cast<size_t>(n) : 0;
}

bool TimedSocket::WaitReadable(boost::system::error_code& error) const {
  for (;;) {
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(
        *read_deadline_ - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd wait{fd_, POLLIN, 0};
    const int ready = ::poll(&wait, 1, static_cast<int>(std::min<int64_t>(left.count(), 1 << 30)));
    if (ready > 0) return true;
    if (ready < 0 && errno != EINTR) {
      error = boost::system::error_code(errno, boost::system::system_category());
      return false;
    }
  }
  error = asio::error::timed_out;
  return false;
}

namespace {

std::string Lower(std::string_view text) {
  std::string lower(text);
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return lower;
}

bool IsIpLiteral(const std::string& host) {
  boost::system::error_code error;
  asio::ip::make_address(host, error);
  return !error;
}

}  // namespace

bool IsServedHost(std::string_view host, const std::vector<std::string>& names) {
  std::string name;
  if (!host.empty() && host.front() == '[') {  // [v6] or [v6]:port.
    const size_t close = host.find(']');
    if (close == std::string_view::npos) return false;
    name = std::string(host.substr(1, close - 1));
  } else {
    name = Lower(host.substr(0, host.rfind(':')));
  }
  if (name.empty()) return false;
  if (IsIpLiteral(name) || name == "localhost") return true;
  return std::find(names.begin(), names.end(), name) != names.end();
}

bool PercentDecode(std::string_view text, std::string* decoded) {
  decoded->clear();
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '+') {
      decoded->push_back(' ');
    } else if (text[i] != '%') {
      decoded->push_back(text[i]);
    } else {
      if (i + 2 >= text.size()) return false;
      const auto hex = [](char c) -> int {
        if (c >= '0' && c <= '9') return c - '0';
        if (c >= 'a' && c <= 'f') return c - 'a' + 10;
        if (c >= 'A' && c <= 'F') return c - 'A' + 10;
        return -1;
      };
      const int high = hex(text[i + 1]), low = hex(text[i + 2]);
      if (high < 0 || low < 0) return false;
      decoded->push_back(static_cast<char>(high * 16 + low));
      i += 2;
    }
  }
  return true;
}

void ResponseWriter::Send(int status, const std::string& content_type, std::string body) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (sent_) return;
  sent_ = true;
  bhttp::response<bhttp::string_body> response{static_cast<bhttp::status>(status), 11};
  response.set(bhttp::field::server, "rsp");
  response.set(bhttp::field::content_type, content_type);
  response.set(bhttp::field::cache_control, "no-store");
  response.body() = std::move(body);
  response.prepare_payload();
  beast::error_code error;
  bhttp::write(*socket_, response, error);
  failed_ = static_cast<bool>(error);
}

bool ResponseWriter::StartStream(const std::string& content_type) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (sent_) return false;
  sent_ = streaming_ = true;
  const std::string header = "HTTP/1.1 200 OK\r\nServer: rsp\r\nContent-Type: " + content_type +
                             "\r\nCache-Control: no-store\r\nConnection: close\r\n"
                             "X-Accel-Buffering: no\r\n\r\n";
  beast::error_code error;
  asio::write(*socket_, asio::buffer(header), error);
  failed_ = static_cast<bool>(error);
  return !failed_;
}

bool ResponseWriter::Write(std::string_view data) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!streaming_ || failed_) return false;
  beast::error_code error;
  asio::write(*socket_, asio::buffer(data.data(), data.size()), error);
  failed_ = static_cast<bool>(error);
  return !failed_;
}

HttpServer::HttpServer(HttpServerOptions options, Handler handler)
    : options_(std::move(options)), handler_(std::move(handler)), acceptor_(io_) {
  for (const std::string& name : options_.allowed_hosts) host_names_.push_back(Lower(name));
  const std::string listen_host = options_.listen.substr(0, options_.listen.rfind(':'));
  if (!listen_host.empty() && !IsIpLiteral(listen_host)) host_names_.push_back(Lower(listen_host));
}

core::Status HttpServer::Start(const HttpServerOptions& options, Handler handler,
                               std::unique_ptr<HttpServer>* server) {
  const size_t colon = options.listen.rfind(':');
  if (colon == std::string::npos) {
    return core::Status::InvalidArgument("listen address '" + options.listen +
                                         "' is not HOST:PORT");
  }
  std::string host = options.listen.substr(0, colon);
  if (host.size() > 1 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  std::unique_ptr<HttpServer> created(new HttpServer(options, std::move(handler)));
  beast::error_code error;
  tcp::resolver resolver(created->io_);
  const auto endpoints = resolver.resolve(host, options.listen.substr(colon + 1), error);
  if (error || endpoints.empty()) {
    return core::Status::InvalidArgument("cannot resolve '" + options.listen +
                                         "': " + error.message());
  }
  const tcp::endpoint endpoint = endpoints.begin()->endpoint();
  auto& acceptor = created->acceptor_;
  acceptor.open(endpoint.protocol(), error);
  if (!error) acceptor.set_option(asio::socket_base::reuse_address(true), error);
  if (!error) acceptor.bind(endpoint, error);
  if (!error) acceptor.listen(asio::socket_base::max_listen_connections, error);
  if (error) {
    return core::Status::Unavailable("cannot listen on " + options.listen + ": " + error.message());
  }
  created->port_ = acceptor.local_endpoint().port();
  HttpServer* raw = created.get();
  created->accept_thread_ = std::thread([raw] { raw->AcceptLoop(); });
  *server = std::move(created);
  return core::Status::Ok();
}

HttpServer::~HttpServer() { Stop(); }

void HttpServer::Stop() {
  if (stopping_.exchange(true)) return;
  beast::error_code ignored;
  // shutdown() wakes the blocked accept(); close() alone does not on Linux.
  ::shutdown(acceptor_.native_handle(), SHUT_RDWR);
  if (accept_thread_.joinable()) accept_thread_.join();
  acceptor_.close(ignored);
  std::list<std::unique_ptr<Connection>> connections;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& connection : connections_) {
      ::shutdown(connection->socket.native_handle(), SHUT_RDWR);
    }
    connections.swap(connections_);
  }
  for (auto& connection : connections) connection->thread.join();
}

void HttpServer::ReapFinished() {
  for (auto it = connections_.begin(); it != connections_.end();) {
    if ((*it)->done) {
      (*it)->thread.join();
      it = connections_.erase(it);
    } else {
      ++it;
    }
  }
}

void HttpServer::AcceptLoop() {
  while (!stopping_) {
    tcp::socket socket(io_);
    beast::error_code error;
    acceptor_.accept(socket, error);
    if (stopping_) return;
    if (error) {
      if (error == asio::error::bad_descriptor || error == asio::error::invalid_argument) return;
      continue;  // EMFILE and the like: try the next one.
    }
    std::string peer = socket.remote_endpoint(error).address().to_string();
    if (error) continue;  // Gone already.
    std::lock_guard<std::mutex> lock(mutex_);
    ReapFinished();
    if (static_cast<int>(connections_.size()) >= options_.max_connections) {
      refusals_.Refuse(::dup(socket.native_handle()), "too many connections");
      continue;
    }
    const auto from_peer = std::count_if(connections_.begin(), connections_.end(),
                                         [&](const auto& other) { return other->peer == peer; });
    if (from_peer >= options_.max_connections_per_peer) {
      refusals_.Refuse(::dup(socket.native_handle()), "too many connections from " + peer);
      continue;
    }
    std::unique_ptr<Connection> connection(
        new Connection{std::move(socket), std::move(peer), {}, {}});
    Connection* raw = connection.get();
    connections_.push_back(std::move(connection));
    raw->thread = std::thread([this, raw] {
      Serve(raw);
      raw->done = true;
    });
  }
}

void HttpServer::Serve(Connection* connection) {
  TimedSocket link(connection->socket.native_handle(),
                   std::chrono::seconds(options_.io_timeout_seconds));
  beast::flat_buffer buffer;
  while (!stopping_) {
    bhttp::request_parser<bhttp::string_body> parser;
    parser.body_limit(options_.max_body_bytes);
    parser.header_limit(16 << 10);
    beast::error_code error;
    link.SetReadDeadline(std::chrono::steady_clock::now() +
                         std::chrono::seconds(options_.request_timeout_seconds));
    bhttp::read(link, buffer, parser, error);
    link.SetReadDeadline(std::nullopt);
    if (error == asio::error::timed_out) {
      if (parser.got_some() || buffer.size() > 0) {  // Part of a request: say why it ends.
        ResponseWriter(&link).Send(408, "text/plain", "request not received in time\n");
      }
      break;
    }
    if (error == bhttp::error::body_limit) {
      ResponseWriter(&link).Send(413, "text/plain", "request body too large\n");
      break;
    }
    if (error) {
      if (error != bhttp::error::end_of_stream && error != asio::error::eof &&
          error != asio::error::connection_reset && error != asio::error::would_block &&
          error != asio::error::try_again && error != asio::error::timed_out &&
          error != asio::error::operation_aborted && buffer.size() > 0) {
        ResponseWriter(&link).Send(400, "text/plain", "malformed request\n");
      }
      break;
    }
    const auto& message = parser.get();
    if (const auto host = message.find(bhttp::field::host);
        host != message.end() &&
        !IsServedHost({host->value().data(), host->value().size()}, host_names_)) {
      ResponseWriter(&link).Send(
          421, "text/plain",
          "this server does not answer for host '" + std::string(host->value()) +
              "' (a page of another site reaching it through DNS rebinding?); start it with "
              "--allowed-host NAME to serve that name\n");
      break;
    }
    Request request;
    request.method = std::string(message.method_string());
    const std::string_view target(message.target().data(), message.target().size());
    const size_t question = target.find('?');
    if (!PercentDecode(target.substr(0, question), &request.path)) {
      ResponseWriter(&link).Send(400, "text/plain", "malformed path\n");
      break;
    }
    if (question != std::string_view::npos) ParseQuery(target.substr(question + 1), &request.query);
    const auto authorization = message.find(bhttp::field::authorization);
    if (authorization != message.end()) {
      const std::string_view value(authorization->value().data(), authorization->value().size());
      constexpr std::string_view kBearer = "Bearer ";
      if (value.substr(0, kBearer.size()) == kBearer) {
        request.bearer_token = std::string(value.substr(kBearer.size()));
      }
    }
    request.body = message.body();
    const bool keep_alive = message.keep_alive();
    ResponseWriter response(&link);
    handler_(request, response);
    if (!response.sent()) response.Send(500, "text/plain", "no response\n");
    if (response.streaming() || !keep_alive) break;
  }
  beast::error_code ignored;
  connection->socket.shutdown(tcp::socket::shutdown_both, ignored);
  connection->socket.close(ignored);
}

}  // namespace rsp::common
