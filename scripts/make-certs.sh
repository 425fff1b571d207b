#!/usr/bin/env bash
# Makes a test certificate authority and certificates with Debian's openssl, for the tests, the
# demo and the containers. Never for production: the keys are unencrypted and the CA is local.
#   make-certs.sh DIR [SERVER_NAME...]
# DIR gets (PEM, EC P-256 keys):
#   ca.pem ca.key                  the test CA
#   server.pem server.key          rsp-server; subjectAltName localhost, 127.0.0.1, rsp-server
#                                  (the name the gateway checks) and each
#                                  SERVER_NAME (compose and Kubernetes service names)
#   gateway.pem gateway.key        the gateway's certificate: its server side to clients and
#                                  its client side to the backends
#   admin.pem writer.pem watcher.pem other-writer.pem web.pem (+ .key)
#                                  client certificates whose subject CN names the principal
#   expired.pem expired.key        a client certificate of this CA that expired yesterday
#   foreign-ca.pem foreign.pem foreign.key
#                                  a client certificate from another CA
#   admin.token writer.token watcher.token
#                                  random bearer tokens, and principals.json (rsp-server
#                                  --principals) naming them by hash and by certificate CN:
#                                  admin, writer, watcher (may watch every session), and
#                                  web (rsp-web's own identity: may watch sessions *-demo)
# Existing files are kept (running it twice is harmless).
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 DIR [SERVER_NAME...]" >&2
  exit 2
fi
dir=$1
shift
mkdir -p "$dir"
cd "$dir"
[ -f ca.pem ] && exit 0

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

# CA NAME DAYS: a self-signed CA certificate NAME.pem.
ca() {
  key "$1.key"
  openssl req -x509 -new -key "$1.key" -out "$1.pem" -days "$3" -subj "/CN=$2" \
    -addext basicConstraints=critical,CA:TRUE -addext keyUsage=critical,keyCertSign,cRLSign
}

# SIGN NAME CN DAYS USAGE [CA] [SAN]: NAME.pem signed by CA (default: ca). Negative DAYS make
# a certificate whose validity ended before it began: expired.
sign() {
  local name=$1 cn=$2 days=$3 usage=$4 authority=${5:-ca} san=${6:-}
  key "$name.key"
  openssl req -new -key "$name.key" -out "$name.csr" -subj "/CN=$cn" 2>/dev/null
  {
    echo "basicConstraints=CA:FALSE"
    echo "keyUsage=critical,digitalSignature"
    echo "extendedKeyUsage=$usage"
    [ -z "$san" ] || echo "subjectAltName=$san"
  } > "$name.ext"
  openssl x509 -req -in "$name.csr" -CA "$authority.pem" -CAkey "$authority.key" \
    -CAcreateserial -out "$name.pem" -days "$days" -extfile "$name.ext" 2>/dev/null
  rm -f "$name.csr" "$name.ext"
}

san="DNS:localhost,IP:127.0.0.1,DNS:rsp-server"
for name in "$@"; do san="$san,DNS:$name"; done

ca ca "RSP test CA" 3650
sign server rsp-server 825 serverAuth ca "$san"
sign gateway rsp-gateway 825 serverAuth,clientAuth ca "$san"
for principal in admin writer watcher other-writer web; do
  sign "$principal" "$principal" 825 clientAuth
done
sign expired writer -1 clientAuth
ca foreign-ca "Another CA" 3650
sign foreign writer 825 clientAuth foreign-ca
rm -f ./*.srl foreign-ca.key

for principal in admin writer watcher; do openssl rand -hex 24 > "$principal.token"; done
token_hash() { printf %s "$(head -n 1 "$1.token")" | sha256sum | cut -d ' ' -f 1; }
cat > principals.json <<JSON
{"principals": [
  {"name": "admin", "roles": ["admin"], "token_sha256": "$(token_hash admin)",
   "certificate_cn": "admin"},
  {"name": "writer", "roles": ["writer"], "token_sha256": "$(token_hash writer)",
   "certificate_cn": "writer"},
  {"name": "watcher", "roles": ["watcher"], "token_sha256": "$(token_hash watcher)",
   "certificate_cn": "watcher", "sessions": ["*"]},
  {"name": "web", "roles": ["watcher"], "certificate_cn": "web", "sessions": ["*-demo"]}
]}
JSON
chmod 600 ./*.key ./*.token
echo "make-certs: test CA and certificates in $(pwd)"
