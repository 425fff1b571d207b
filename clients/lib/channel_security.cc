#include "clients/lib/channel_security.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/support/client_interceptor.h>

#include <cstdlib>
#include <fstream>
#include <mutex>

#include "common/command_line.h"
#include "common/transport_security.h"

namespace rsp::clients {
namespace {

// Adds the bearer token to every call's metadata. An interceptor rather than gRPC's call
// credentials, which are never sent over plaintext (loopback development servers).
class TokenInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string* header) : header_(header) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", *header_);
    }
    methods->Proceed();
  }

 private:
  const std::string* header_;
};

class TokenInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(const std::string& token) : header_("Bearer " + token) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(&header_);
  }

 private:
  const std::string header_;  // Lives as long as the channel that owns the factory.
};

std::mutex default_mutex;
ChannelCredentials& DefaultCredentials() {
  static ChannelCredentials credentials;
  return credentials;
}

}  // namespace

void AddChannelSecurityFlags(CLI::App* app, ChannelSecurity* security) {
  app->add_flag("--tls", security->tls, "connect with TLS (trusting the system's CAs)");
  app->add_option("--tls-ca", security->ca_file,
                  "connect with TLS, trusting the CA in this PEM file")
      ->check(CLI::ExistingFile);
  app->add_option("--tls-cert", security->cert_file,
                  "client certificate (PEM) for mutual TLS; with --tls-key")
      ->check(CLI::ExistingFile);
  app->add_option("--tls-key", security->key_file, "the client certificate's key (PEM)")
      ->check(CLI::ExistingFile);
  app->add_option("--tls-server-name", security->server_name,
                  "the name the server's certificate must hold (default: the address's host)");
  app->add_option("--token-file", security->token_file,
                  "a file holding this client's bearer token (default: $RSP_TOKEN)")
      ->check(CLI::ExistingFile);
  app->add_flag("--insecure", security->insecure,
                "allow plaintext to a server that is not on loopback");
}

core::Status LoadChannelCredentials(const ChannelSecurity& security,
                                    const std::vector<std::string>& addresses,
                                    ChannelCredentials* credentials) {
  ChannelCredentials loaded;
  loaded.insecure = security.insecure;
  loaded.server_name = security.server_name;
  const bool tls = security.tls || !security.ca_file.empty() || !security.cert_file.empty();
  if (security.cert_file.empty() != security.key_file.empty()) {
    return core::Status::InvalidArgument("--tls-cert and --tls-key go together");
  }
  if (tls) {
    grpc::SslCredentialsOptions options;
    if (!security.ca_file.empty()) {
      RSP_RETURN_IF_ERROR(
          common::ReadPemFile(security.ca_file, "--tls-ca", &options.pem_root_certs));
    }
    if (!security.cert_file.empty()) {
      RSP_RETURN_IF_ERROR(
          common::ReadPemFile(security.cert_file, "--tls-cert", &options.pem_cert_chain));
      RSP_RETURN_IF_ERROR(
          common::ReadPemFile(security.key_file, "--tls-key", &options.pem_private_key));
    }
    loaded.transport = grpc::SslCredentials(options);
  } else if (!security.server_name.empty()) {
    return core::Status::InvalidArgument("--tls-server-name needs --tls or --tls-ca");
  }
  if (!security.token_file.empty()) {
    std::ifstream file(security.token_file);
    std::getline(file, loaded.token);
    if (loaded.token.empty()) {
      return core::Status::InvalidArgument("--token-file " + security.token_file +
                                           ": no token on its first line");
    }
  } else if (const char* token = std::getenv("RSP_TOKEN"); token && *token) {
    loaded.token = token;
  }
  if (!common::IsHeaderToken(loaded.token)) {
    return core::Status::InvalidArgument(
        "the bearer token (" +
        (security.token_file.empty() ? std::string("$RSP_TOKEN") : "--token-file") +
        ") holds a space, a control character or a non-ASCII byte");
  }
  for (const auto& address : addresses) {
    if (!tls && !security.insecure && !address.empty() && !common::IsLoopback(address)) {
      return core::Status::InvalidArgument(
          "plaintext to " + address +
          " (not loopback) would expose the robot's data and token: use --tls-ca (or --tls), "
          "or --insecure to allow it");
    }
  }
  *credentials = std::move(loaded);
  return core::Status::Ok();
}

bool UseChannelSecurity(const ChannelSecurity& security, const std::vector<std::string>& addresses,
                        const std::string& program, std::ostream& err) {
  ChannelCredentials credentials;
  const core::Status status = LoadChannelCredentials(security, addresses, &credentials);
  if (!status.ok()) {
    err << program << ": " << status.message() << "\n";
    return false;
  }
  SetDefaultChannelCredentials(std::move(credentials));
  return true;
}

void SetDefaultChannelCredentials(ChannelCredentials credentials) {
  std::lock_guard<std::mutex> lock(default_mutex);
  DefaultCredentials() = std::move(credentials);
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelCredentials& credentials,
                                           int max_message_bytes) {
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(max_message_bytes);
  arguments.SetMaxSendMessageSize(max_message_bytes);
  // A robot's link drops and comes back: reconnect quickly rather than after gRPC's default 1 s+.
  arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 50);
  arguments.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 50);
  arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  if (!credentials.server_name.empty()) {
    arguments.SetSslTargetNameOverride(credentials.server_name);
  }
  const auto transport =
      credentials.transport ? credentials.transport : grpc::InsecureChannelCredentials();
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> factories;
  if (!credentials.token.empty()) {
    factories.push_back(std::make_unique<TokenInterceptorFactory>(credentials.token));
  }
  return grpc::experimental::CreateCustomChannelWithInterceptors(address, transport, arguments,
                                                                 std::move(factories));
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, int max_message_bytes) {
  ChannelCredentials credentials;
  {
    std::lock_guard<std::mutex> lock(default_mutex);
    credentials = DefaultCredentials();
  }
  return MakeChannel(address, credentials, max_message_bytes);
}

int ParseClientCommandLine(CLI::App* app, int argc, char** argv, ChannelSecurity* security,
                           const std::vector<const std::string*>& servers,
                           const std::string& program) {
  AddChannelSecurityFlags(app, security);
  if (const int exit_code = common::ParseCommandLine(app, argc, argv); exit_code >= 0) {
    return exit_code;
  }
  std::vector<std::string> addresses;
  for (const std::string* server : servers) addresses.push_back(*server);
  return UseChannelSecurity(*security, addresses, program) ? -1 : 2;
}

}  // namespace rsp::clients
