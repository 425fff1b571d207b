// rsp-server: hosts SLAM sessions over gRPC until SIGINT or SIGTERM, then stops gracefully.
#include <spdlog/spdlog.h>

#include <csignal>
#include <fstream>
#include <iostream>
#include <map>
#include <string>

#include "server/rsp_server.h"

namespace {

constexpr char kUsage[] = R"(usage: rsp-server [options]
Hosts many SLAM sessions behind the rsp.v1.SlamService gRPC API (plus grpc.health.v1 and
server reflection).

  --listen HOST:PORT       address to listen on (default 127.0.0.1:50051; port 0 picks one)
  --port-file FILE         write the chosen port to FILE once listening
  --max-sessions N         sessions held at once (default 100)
  --max-message-bytes N    largest message accepted or sent (default 4194304)
  --queue N                per-session input queue bound (default 4096)
  --watcher-queue N        per-watcher update queue bound before conflation (default 64)
  --log-level LEVEL        trace, debug, info (default), warn, error, off
  --help                   this text
)";

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> flags;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (arg.rfind("--", 0) != 0 || i + 1 >= argc) {
      std::cerr << "rsp-server: bad argument '" << arg << "'\n" << kUsage;
      return 2;
    }
    flags[arg] = argv[++i];
  }
  rsp::server::ServerOptions options;
  std::string port_file;
  try {
    for (const auto& [flag, value] : flags) {
      if (flag == "--listen") options.listen = value;
      else if (flag == "--port-file") port_file = value;
      else if (flag == "--max-sessions") options.max_sessions = std::stoi(value);
      else if (flag == "--max-message-bytes") options.max_message_bytes = std::stoi(value);
      else if (flag == "--queue") options.input_queue_capacity = std::stoi(value);
      else if (flag == "--watcher-queue") options.watcher_queue_capacity = std::stoi(value);
      else if (flag == "--log-level") spdlog::set_level(spdlog::level::from_str(value));
      else throw std::invalid_argument("unknown option " + flag);
    }
  } catch (const std::exception& e) {
    std::cerr << "rsp-server: " << e.what() << "\n" << kUsage;
    return 2;
  }

  // Signals are taken synchronously by this thread; every other thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::unique_ptr<rsp::server::RspServer> server;
  const rsp::core::Status status = rsp::server::RspServer::Start(options, &server);
  if (!status.ok()) {
    std::cerr << "rsp-server: " << status.message() << "\n";
    return 1;
  }
  const std::string host = options.listen.substr(0, options.listen.rfind(':'));
  spdlog::info("rsp-server listening on {}:{}", host, server->port());
  if (!port_file.empty()) {
    std::ofstream(port_file + ".tmp") << server->port() << "\n";
    std::rename((port_file + ".tmp").c_str(), port_file.c_str());
  }
  int signal = 0;
  sigwait(&signals, &signal);
  spdlog::info("rsp-server: signal {}, finishing in-flight work", signal);
  server->Shutdown();
  spdlog::info("rsp-server stopped");
  return 0;
}
