#include "clients/lib/local_server.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <thread>
#include <vector>

#include "proto/grpc/health/v1/health.grpc.pb.h"

namespace rsp::clients {
namespace {

bool IsExecutable(const std::filesystem::path& path) {
  return std::filesystem::is_regular_file(path) && access(path.c_str(), X_OK) == 0;
}

// SERVING from the standard health service at `address` before `deadline`.
bool WaitForServing(const std::string& address, std::chrono::system_clock::time_point deadline) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  while (std::chrono::system_clock::now() < deadline) {
    grpc::ClientContext context;
    context.set_deadline(
        std::min(deadline, std::chrono::system_clock::now() + std::chrono::seconds(2)));
    context.set_wait_for_ready(true);
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    if (stub->Check(&context, request, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

}  // namespace

std::string FindServerBinary() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  if (!error && IsExecutable(self.parent_path() / "rsp-server")) {
    return (self.parent_path() / "rsp-server").string();
  }
  if (const char* path = std::getenv("PATH")) {
    std::stringstream folders(path);
    for (std::string folder; std::getline(folders, folder, ':');) {
      if (!folder.empty() && IsExecutable(std::filesystem::path(folder) / "rsp-server")) {
        return (std::filesystem::path(folder) / "rsp-server").string();
      }
    }
  }
  return {};
}

core::Status LocalServer::Start(const std::string& binary, std::chrono::milliseconds timeout,
                                std::unique_ptr<LocalServer>* server) {
  const std::string program = binary.empty() ? FindServerBinary() : binary;
  if (program.empty() || !IsExecutable(program)) {
    return core::Status::NotFound((binary.empty()
                                       ? std::string("no rsp-server beside this program or on PATH")
                                       : "no executable rsp-server at " + binary) +
                                  ": give --server HOST:PORT, or --server-binary PATH");
  }
  std::unique_ptr<LocalServer> started(new LocalServer());
  std::vector<char> folder_name = {'/', 't', 'm', 'p', '/', 'r', 's', 'p', '-', 's', 'e', 'r',
                                   'v', 'e', 'r', '.', 'X', 'X', 'X', 'X', 'X', 'X', '\0'};
  if (mkdtemp(folder_name.data()) == nullptr) {
    return core::Status::Unavailable("cannot make a scratch folder in /tmp for rsp-server");
  }
  started->folder_ = folder_name.data();
  const std::string port_file = started->folder_ + "/port";
  started->process_ = ChildProcess(
      {program, "--listen", "127.0.0.1:0", "--port-file", port_file, "--log-level", "warn"},
      SIGTERM);  // Its warnings and errors go to our stderr.
  // Its port, once it listens; a server that exits first has said why on stderr.
  const auto deadline = std::chrono::system_clock::now() + timeout;
  int port = 0;
  bool exited = false;
  while (port <= 0 && !exited && std::chrono::system_clock::now() < deadline) {
    port = ReadPortFile(port_file, std::chrono::milliseconds(20));
    exited = port <= 0 && started->process_.WaitFor(std::chrono::milliseconds(0)).has_value();
  }
  started->address_ = "127.0.0.1:" + std::to_string(port);
  if (port <= 0 || !WaitForServing(started->address_, deadline)) {
    return core::Status::Unavailable(
        program +
        (exited ? " exited before it listened"
                : " did not become SERVING within " + std::to_string(timeout.count()) + " ms"));
  }
  *server = std::move(started);
  return core::Status::Ok();
}

LocalServer::~LocalServer() {
  process_.Stop(SIGTERM);
  std::error_code error;
  if (!folder_.empty()) std::filesystem::remove_all(folder_, error);  // Ours: made in Start.
}

}  // namespace rsp::clients
