#include "tests/support/headless_chromium.h"

#include <openssl/evp.h>

#include <boost/asio/connect.hpp>
#include <boost/beast/core/buffers_to_string.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <filesystem>
#include <fstream>
#include <thread>

#include "tests/support/http_client.h"

namespace rsp::testing {

namespace asio = boost::asio;
namespace beast = boost::beast;
using asio::ip::tcp;
using nlohmann::json;

namespace {

std::string DecodeBase64(const std::string& text) {
  std::string bytes(text.size() / 4 * 3 + 3, '\0');
  const int length = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(bytes.data()),
                                     reinterpret_cast<const unsigned char*>(text.data()),
                                     static_cast<int>(text.size()));
  if (length < 0) return {};
  size_t padding = 0;
  for (size_t k = text.size(); k > 0 && text[k - 1] == '='; --k) ++padding;
  bytes.resize(static_cast<size_t>(length) - padding);
  return bytes;
}

}  // namespace

bool HeadlessChromium::Start(const std::string& folder, int width, int height, std::string* error) {
  if (!std::filesystem::exists(kBinary)) {
    *error = std::string(kBinary) + " is not installed (scripts/setup.sh installs chromium)";
    return false;
  }
  const std::string profile = folder + "/chromium-profile";
  log_ = folder + "/chromium.log";
  process_ = ChildProcess(
      {kBinary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
       "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--mute-audio",
       "--hide-scrollbars", "--remote-debugging-port=0", "--user-data-dir=" + profile,
       "--window-size=" + std::to_string(width) + "," + std::to_string(height), "about:blank"},
      SIGTERM, log_);
  // Chromium names its DevTools port in the profile once it listens.
  const std::string port_file = profile + "/DevToolsActivePort";
  int port = 0;
  for (int k = 0; k < 600 && port == 0; ++k) {
    std::ifstream(port_file) >> port;
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (port == 0) {
    *error = "chromium did not open its DevTools port within 30 s: " + ReadFile(log_);
    return false;
  }
  std::string page_path;
  for (int k = 0; k < 100 && page_path.empty(); ++k) {
    const HttpResponse list = HttpRequest(port, "/json/list");
    if (list.status == 200) {
      for (const auto& target : json::parse(list.body, nullptr, false)) {
        if (target.value("type", "") == "page") {
          const std::string url = target.value("webSocketDebuggerUrl", "");
          page_path = url.substr(url.find("/devtools/"));
          break;
        }
      }
    }
    if (page_path.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (page_path.empty()) {
    *error = "chromium listed no page target";
    return false;
  }
  socket_ = std::make_unique<beast::websocket::stream<tcp::socket>>(io_);
  beast::error_code failure;
  socket_->next_layer().connect(
      {asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)}, failure);
  if (!failure) {
    // No read timeout: Asio's blocking reads would ignore SO_RCVTIMEO; a hung browser is
    // bounded by the test's own timeout (ctest's).
    socket_->read_message_max(256 << 20);  // Screenshots.
    socket_->handshake("127.0.0.1:" + std::to_string(port), page_path, failure);
  }
  if (failure) {
    *error = "DevTools WebSocket: " + failure.message();
    return false;
  }
  return !Call("Page.enable", json::object()).is_null();
}

HeadlessChromium::~HeadlessChromium() {
  if (socket_ && socket_->is_open()) {
    beast::error_code ignored;
    socket_->close(beast::websocket::close_code::normal, ignored);
  }
  if (process_.running()) process_.Stop(SIGTERM);
}

json HeadlessChromium::Call(const std::string& method, const json& params) {
  if (!socket_) return nullptr;
  const int id = next_id_++;
  beast::error_code error;
  socket_->text(true);
  socket_->write(asio::buffer(json{{"id", id}, {"method", method}, {"params", params}}.dump()),
                 error);
  while (!error) {
    beast::flat_buffer buffer;
    socket_->read(buffer, error);
    if (error) break;
    json message = json::parse(beast::buffers_to_string(buffer.data()), nullptr, false);
    if (message.is_discarded() || !message.contains("id") || message["id"] != id) continue;
    if (message.contains("error")) return nullptr;
    return message["result"];
  }
  return nullptr;
}

bool HeadlessChromium::Navigate(const std::string& url) {
  const json navigated = Call("Page.navigate", {{"url", url}});
  if (navigated.is_null() || navigated.contains("errorText")) return false;
  return WaitFor("document.readyState === 'complete'", std::chrono::seconds(30));
}

json HeadlessChromium::Evaluate(const std::string& expression, std::string* error) {
  const json result =
      Call("Runtime.evaluate",
           {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}});
  if (result.is_null()) {
    if (error) *error = "the call failed";
    return nullptr;
  }
  if (result.contains("exceptionDetails")) {
    if (error) *error = result["exceptionDetails"].dump();
    return nullptr;
  }
  return result["result"].value("value", json());
}

bool HeadlessChromium::WaitFor(const std::string& expression, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (Evaluate("Boolean(" + expression + ")") == json(true)) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

bool HeadlessChromium::Screenshot(const std::string& path) {
  const json shot = Call("Page.captureScreenshot", {{"format", "png"}});
  if (shot.is_null() || !shot.contains("data")) return false;
  const std::string png = DecodeBase64(shot["data"].get<std::string>());
  std::ofstream file(path, std::ios::binary);
  file << png;
  return file && png.size() > 8;
}

}  // namespace rsp::testing
