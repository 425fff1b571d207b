#ifndef RSP_TESTS_SUPPORT_HEADLESS_CHROMIUM_H_
#define RSP_TESTS_SUPPORT_HEADLESS_CHROMIUM_H_

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/websocket.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/support/child_process.h"

// Debian's chromium, headless, driven over the Chrome DevTools Protocol (a WebSocket, with
// Boost.Beast): load a page, evaluate JavaScript in it, take screenshots. For tests of the
// web viewer in a real browser.
namespace rsp::testing {

class HeadlessChromium {
 public:
  static constexpr const char* kBinary = "/usr/bin/chromium";

  // Starts the browser with its profile in `folder` (its log goes there too) and attaches to
  // its first page. False with `error` set when the browser is missing or does not come up.
  bool Start(const std::string& folder, int width, int height, std::string* error);
  ~HeadlessChromium();

  // Loads `url` and waits for its load event.
  bool Navigate(const std::string& url);
  // The value of a JavaScript expression (JSON-able; a promise is awaited); null on an
  // exception, with its text in `error` when given.
  nlohmann::json Evaluate(const std::string& expression, std::string* error = nullptr);
  // Polls `expression` until it is true or `timeout` passes.
  bool WaitFor(const std::string& expression, std::chrono::milliseconds timeout);
  // The page as PNG to `path`.
  bool Screenshot(const std::string& path);

 private:
  // One DevTools command and its result; null on failure. Events in between are skipped.
  nlohmann::json Call(const std::string& method, const nlohmann::json& params);

  ChildProcess process_;
  boost::asio::io_context io_;
  std::unique_ptr<boost::beast::websocket::stream<boost::asio::ip::tcp::socket>> socket_;
  int next_id_ = 1;
  std::string log_;
};

}  // namespace rsp::testing

#endif  // RSP_TESTS_SUPPORT_HEADLESS_CHROMIUM_H_
