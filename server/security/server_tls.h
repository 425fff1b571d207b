#ifndef RSP_SERVER_SECURITY_SERVER_TLS_H_
#define RSP_SERVER_SECURITY_SERVER_TLS_H_

#include <grpcpp/security/server_credentials.h>

#include <memory>
#include <string>

#include "core/common/status.h"

namespace rsp::server {

// The server's side of TLS (PEM files, read once at start).
struct ServerTls {
  std::string cert_file;       // The server's certificate chain; empty: plaintext.
  std::string key_file;        // Its private key.
  std::string client_ca_file;  // Verify client certificates against this CA (mutual TLS).
  bool require_client_certificate = false;  // Refuse a handshake without one.

  bool enabled() const { return !cert_file.empty(); }
  core::Status Validate() const;
};

// TLS credentials from the files, or plaintext ones when TLS is off. A client certificate
// is verified when presented (required with require_client_certificate); its subject's
// common name can then name the caller's principal.
core::Status MakeServerCredentials(const ServerTls& tls,
                                   std::shared_ptr<grpc::ServerCredentials>* credentials);

}  // namespace rsp::server

#endif  // RSP_SERVER_SECURITY_SERVER_TLS_H_
