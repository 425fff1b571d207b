// rsp-health: asks a server's standard gRPC health service (grpc.health.v1) whether it serves.
// Exit status 0 when SERVING, 1 otherwise: the container HEALTHCHECK and scripts use it.
#include <chrono>
#include <iostream>
#include <string>

#include "clients/lib/channel_security.h"
#include "common/command_line.h"
#include "proto/grpc/health/v1/health.grpc.pb.h"

int main(int argc, char** argv) {
  std::string server = "127.0.0.1:50051", service;
  int timeout_ms = 2000;
  CLI::App app(
      "Checks grpc.health.v1.Health/Check on a server; prints the status; exits 0 only when "
      "SERVING.",
      "rsp-health");
  app.add_option("--server", server, "the server")
      ->check(rsp::common::kHostPort)
      ->capture_default_str();
  app.add_option("--service", service, "the service to ask about (\"\": the whole server)");
  app.add_option("--timeout-ms", timeout_ms, "deadline of the call")
      ->check(rsp::common::kPositive)
      ->capture_default_str();
  rsp::clients::ChannelSecurity security;
  if (const int exit_code = rsp::clients::ParseClientCommandLine(&app, argc, argv, &security,
                                                                 {&server}, "rsp-health");
      exit_code >= 0) {
    return exit_code;
  }
  auto stub = grpc::health::v1::Health::NewStub(rsp::clients::MakeChannel(server));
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
