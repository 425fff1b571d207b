#!/bin/sh
# Prints the gateway's nginx config: listening on LISTEN, routing to the rsp-server BACKENDs.
#   render-config.sh [--tls DIR] LISTEN BACKEND...
#       e.g. render-config.sh --tls /etc/rsp-tls 0.0.0.0:8443 rsp-0:50051 rsp-1:50051
# Backends are never marked down (max_fails=0): a session's calls keep going to its owner and
# fail with UNAVAILABLE while it is away, instead of being sent to a server that lacks the session.
# With --tls, DIR holds gateway.pem and gateway.key (scripts/make-certs.sh makes them) and ca.pem:
# the gateway serves TLS to clients, and talks TLS to the backends, verifying that their
# certificates are the CA's and name "rsp-server", and showing its own as a client certificate.
# Callers authenticate to the backends with their bearer tokens, which nginx passes through
# (client certificates end at the gateway).
set -eu
tls=""
if [ "${1:-}" = "--tls" ]; then
  tls=$2
  shift 2
fi
if [ $# -lt 2 ]; then
  echo "usage: $0 [--tls DIR] LISTEN BACKEND..." >&2
  exit 2
fi
listen=$1
shift
backends=""
for backend in "$@"; do
  backends="${backends}    server ${backend} max_fails=0;\n"
done
listen_tls="" server_tls="" scheme=grpc upstream_tls=""
if [ -n "$tls" ]; then
  listen_tls=" ssl"
  server_tls="    ssl_certificate $tls/gateway.pem;\n    ssl_certificate_key $tls/gateway.key;\n    ssl_protocols TLSv1.2 TLSv1.3;"
  scheme=grpcs
  upstream_tls="      grpc_ssl_trusted_certificate $tls/ca.pem;\n      grpc_ssl_verify on;\n      grpc_ssl_name rsp-server;\n      grpc_ssl_certificate $tls/gateway.pem;\n      grpc_ssl_certificate_key $tls/gateway.key;\n      grpc_ssl_session_reuse on;"
fi
template="$(dirname "$0")/nginx.conf.template"
awk -v listen="$listen" -v backends="$backends" -v listen_tls="$listen_tls" \
  -v server_tls="$server_tls" -v scheme="$scheme" -v upstream_tls="$upstream_tls" '
  /^@BACKENDS@$/ { printf "%s", backends; next }
  /^@SERVER_TLS@$/ { if (server_tls != "") printf "%s\n", server_tls; next }
  /^@UPSTREAM_TLS@$/ { if (upstream_tls != "") printf "%s\n", upstream_tls; next }
  { gsub(/@LISTEN_TLS@/, listen_tls); gsub(/@LISTEN@/, listen); gsub(/@SCHEME@/, scheme); print }
' "$template"
