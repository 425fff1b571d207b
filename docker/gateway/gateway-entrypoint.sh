#!/bin/sh
# Starts the gateway in the foreground: the config mounted at /etc/rsp-gateway/nginx.conf if
# there is one, else one rendered from RSP_GATEWAY_LISTEN, RSP_BACKENDS and RSP_GATEWAY_TLS
# (a certificate folder; empty: plaintext).
set -eu
prefix=/var/lib/rsp-gateway
config=/etc/rsp-gateway/nginx.conf
mkdir -p "$prefix/temp"
if [ ! -f "$config" ]; then
  config=$prefix/nginx.conf
  # shellcheck disable=SC2086  # RSP_BACKENDS is a list.
  tls=${RSP_GATEWAY_TLS:-}
  /usr/share/rsp-gateway/render-config.sh ${tls:+--tls "$tls"} "$RSP_GATEWAY_LISTEN" $RSP_BACKENDS \
    > "$config"
fi
exec nginx -e stderr -p "$prefix/" -c "$config" -g "daemon off; pid $prefix/nginx.pid;"
