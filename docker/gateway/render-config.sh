#!/bin/sh
# Prints the gateway's nginx config: listening on LISTEN, routing to the rsp-server BACKENDs.
#   render-config.sh LISTEN BACKEND...     e.g. render-config.sh 0.0.0.0:8080 rsp-0:50051 rsp-1:50051
# Backends are never marked down (max_fails=0): a session's calls keep going to its owner and
# fail with UNAVAILABLE while it is away, instead of being sent to a server that lacks the session.
set -eu
if [ $# -lt 2 ]; then
  echo "usage: $0 LISTEN BACKEND..." >&2
  exit 2
fi
listen=$1
shift
backends=""
for backend in "$@"; do
  backends="${backends}    server ${backend} max_fails=0;\n"
done
template="$(dirname "$0")/nginx.conf.template"
awk -v listen="$listen" -v backends="$backends" '
  /^@BACKENDS@$/ { printf "%s", backends; next }
  { gsub(/@LISTEN@/, listen); print }
' "$template"
