#ifndef RSP_CLIENTS_LIB_CHANNEL_SECURITY_H_
#define RSP_CLIENTS_LIB_CHANNEL_SECURITY_H_

#include <grpcpp/security/credentials.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "core/common/status.h"

// How a client reaches rsp-server: TLS (optionally with a client certificate), a bearer
// token, or plaintext on loopback (or with --insecure).
namespace rsp::clients {

// What the command line says (the same flags on every client).
struct ChannelSecurity {
  bool tls = false;       // --tls: TLS, trusting the system's CAs unless --tls-ca.
  std::string ca_file;    // --tls-ca: the CA that signed the server (implies --tls).
  std::string cert_file;  // --tls-cert and --tls-key: a client certificate (mutual TLS).
  std::string key_file;
  std::string server_name;  // --tls-server-name: the name the server's certificate must hold.
  std::string token_file;   // --token-file: a bearer token (else $RSP_TOKEN, if set).
  bool insecure = false;    // --insecure: plaintext to a server off loopback.
};

void AddChannelSecurityFlags(CLI::App* app, ChannelSecurity* security);

// The loaded form: what every channel of a client uses.
struct ChannelCredentials {
  std::shared_ptr<grpc::ChannelCredentials> transport;  // Null: plaintext.
  std::string server_name;
  std::string token;  // Sent as "authorization: Bearer TOKEN" on every call ("" : none).
  bool insecure = false;
};

// Reads the files, then checks `addresses`: plaintext to an address off loopback needs
// --insecure. INVALID_ARGUMENT naming the flag or the address.
core::Status LoadChannelCredentials(const ChannelSecurity& security,
                                    const std::vector<std::string>& addresses,
                                    ChannelCredentials* credentials);

// For a client's main: loads the credentials and makes them the default; false after
// printing the error to `err` as "program: message".
bool UseChannelSecurity(const ChannelSecurity& security, const std::vector<std::string>& addresses,
                        const std::string& program, std::ostream& err = std::cerr);

// A client main's command line: the channel security flags added to `app`, then parsed, then
// the credentials loaded for `servers` (flag variables, read after parsing). -1 to go on, else
// the exit code: 0 after --help, 2 after an error (printed as "program: message").
int ParseClientCommandLine(CLI::App* app, int argc, char** argv, ChannelSecurity* security,
                           const std::vector<const std::string*>& servers,
                           const std::string& program);

// What MakeChannel(address) uses from now on (a client's main sets it once from its flags).
void SetDefaultChannelCredentials(ChannelCredentials credentials);

// A channel to HOST:PORT with RSP's message size limit and the client's credentials
// (SetDefaultChannelCredentials; plaintext until set).
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           int max_message_bytes = 4 << 20);

// A channel to HOST:PORT with RSP's message size limit, with these credentials.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ChannelCredentials& credentials,
                                           int max_message_bytes = 4 << 20);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_LIB_CHANNEL_SECURITY_H_
