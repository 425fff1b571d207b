#include "server/security/server_tls.h"

#include "common/transport_security.h"

namespace rsp::server {

core::Status ServerTls::Validate() const {
  if (cert_file.empty() != key_file.empty()) {
    return core::Status::InvalidArgument("--tls-cert and --tls-key go together");
  }
  if (!client_ca_file.empty() && !enabled()) {
    return core::Status::InvalidArgument("--tls-client-ca needs --tls-cert and --tls-key");
  }
  if (require_client_certificate && client_ca_file.empty()) {
    return core::Status::InvalidArgument("--require-client-cert needs --tls-client-ca");
  }
  return core::Status::Ok();
}

core::Status MakeServerCredentials(const ServerTls& tls,
                                   std::shared_ptr<grpc::ServerCredentials>* credentials) {
  RSP_RETURN_IF_ERROR(tls.Validate());
  if (!tls.enabled()) {
    *credentials = grpc::InsecureServerCredentials();
    return core::Status::Ok();
  }
  grpc::SslServerCredentialsOptions options(
      tls.client_ca_file.empty()       ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
      : tls.require_client_certificate ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
                                       : GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_AND_VERIFY);
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  RSP_RETURN_IF_ERROR(common::ReadPemFile(tls.cert_file, "--tls-cert", &pair.cert_chain));
  RSP_RETURN_IF_ERROR(common::ReadPemFile(tls.key_file, "--tls-key", &pair.private_key));
  options.pem_key_cert_pairs.push_back(std::move(pair));
  if (!tls.client_ca_file.empty()) {
    RSP_RETURN_IF_ERROR(
        common::ReadPemFile(tls.client_ca_file, "--tls-client-ca", &options.pem_root_certs));
  }
  *credentials = grpc::SslServerCredentials(options);
  return core::Status::Ok();
}

}  // namespace rsp::server
