// rsp-health: asks a server's standard gRPC health service (grpc.health.v1) whether it serves.
// Exit status 0 when SERVING, 1 otherwise: the container HEALTHCHECK and scripts use it.
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include <chrono>
#include <iostream>
#include <string>

#include "proto/grpc/health/v1/health.grpc.pb.h"

namespace {

constexpr char kUsage[] =
    R"(usage: rsp-health [--server HOST:PORT] [--service NAME] [--timeout-ms N]
Checks grpc.health.v1.Health/Check on a server; prints the status; exits 0 only when SERVING.

  --server HOST:PORT   the server (default 127.0.0.1:50051)
  --service NAME       the service to ask about (default "": the whole server)
  --timeout-ms N       deadline of the call (default 2000)
  --help               this text
)";

}  // namespace

int main(int argc, char** argv) {
  std::string server = "127.0.0.1:50051", service;
  int timeout_ms = 2000;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (i + 1 >= argc) {
      std::cerr << "rsp-health: " << arg << " needs a value\n" << kUsage;
      return 2;
    }
    const std::string value = argv[++i];
    if (arg == "--server") {
      server = value;
    } else if (arg == "--service") {
      service = value;
    } else if (arg == "--timeout-ms") {
      try {
        timeout_ms = std::stoi(value);
      } catch (const std::exception&) {
        std::cerr << "rsp-health: --timeout-ms takes a number, got '" << value << "'\n";
        return 2;
      }
    } else {
      std::cerr << "rsp-health: bad argument '" << arg << "'\n" << kUsage;
      return 2;
    }
  }
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(server, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) {
    std::cerr << "rsp-health: " << server << ": " << status.error_message() << " (code "
              << status.error_code() << ")\n";
    return 1;
  }
  std::cout << server << ": "
            << grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status()) << "\n";
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 1;
}
