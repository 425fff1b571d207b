#!/usr/bin/env bash
# Proves docker/Dockerfile builds and runs, with no container registry and no container runtime:
#   1. a Debian 12 base image made here: debootstrap from Debian's archive, `podman import`ed
#      and tagged debian:bookworm (skipped when that image already exists);
#   2. `podman build --isolation=chroot` of the runtime and gateway images;
#   3. each image's filesystem exported and run with chroot in fresh network, mount and PID
#      namespaces (only a loopback interface, like a container): rsp-server as the image's own
#      entrypoint and user, its HEALTHCHECK command exactly as the image declares it, one short
#      session through it (rsp-eval), and the same session again through the gateway image;
#      everything with TLS and a bearer token from a test CA (scripts/make-certs.sh) placed
#      where the images expect the mounted secret, /etc/rsp-tls.
# Needs root (debootstrap, chroot, namespaces) and about 15 minutes on 2 cores; the work goes to
# build-docker/ (or $RSP_DOCKER_DIR). The Debian mirror is the one apt uses on this machine
# (its deb822 .sources or one-line sources); RSP_DEBIAN_MIRROR overrides it.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=${RSP_DOCKER_DIR:-$root/build-docker}
# The first Debian archive (not its security suite) in apt's sources.
apt_mirror() {
  {
    grep -hsE '^URIs:' /etc/apt/sources.list.d/*.sources || true
    grep -hsE '^deb ' /etc/apt/sources.list /etc/apt/sources.list.d/*.list || true
  } | sed -E 's/^URIs: *//; s/^deb +(\[[^]]*\] +)?//' | awk '$1 !~ /-security/ {print $1}' |
    awk 'NR == 1'
}
mirror=${RSP_DEBIAN_MIRROR:-$(apt_mirror)}
if [ -z "$mirror" ]; then
  echo "check.sh: no Debian archive in apt's sources; set RSP_DEBIAN_MIRROR" >&2
  exit 1
fi
mkdir -p "$work"
start=$(date +%s)
step() { echo "== [$(($(date +%s) - start)) s] $*"; }

[ "$(id -u)" -eq 0 ] || exec sudo "$0" "$@"
"$root/scripts/setup.sh" --containers

if podman image exists debian:bookworm; then
  step "base image debian:bookworm exists"
else
  step "debootstrap bookworm from $mirror"
  rm -rf "$work/base"
  debootstrap --variant=minbase bookworm "$work/base" "$mirror" > "$work/debootstrap.log"
  tar -C "$work/base" -c . | podman import - debian:bookworm > /dev/null 2>&1
  rm -rf "$work/base"
fi

for target in runtime gateway; do
  step "podman build --target $target"
  podman build --isolation=chroot --format docker -f "$root/docker/Dockerfile" \
    --target "$target" -t "rsp-$target:check" "$root" > "$work/build-$target.log" 2>&1 \
    || { tail -n 30 "$work/build-$target.log"; exit 1; }
  rm -rf "$work/$target"
  mkdir -p "$work/$target"
  container=$(podman create "rsp-$target:check")
  podman export "$container" | tar -C "$work/$target" -x
  podman rm "$container" > /dev/null
done
podman image inspect rsp-runtime:check > "$work/runtime-image.json"
podman image inspect rsp-gateway:check > "$work/gateway-image.json"
step "images built: $(podman image inspect rsp-runtime:check --format '{{.Size}}') bytes (runtime)"

# What the images declare, read back from them: entrypoint, default command, user, healthcheck.
declared() {  # declared IMAGE FIELD -> the field as shell words
  python3 -c 'import json, shlex, sys
image = json.load(open(sys.argv[1]))[0]
if sys.argv[2] == "Healthcheck":
    value = (image.get("Healthcheck") or {}).get("Test", [])[1:]  # after "CMD"
else:
    value = image["Config"].get(sys.argv[2]) or []
print(" ".join(shlex.quote(v) for v in ([value] if isinstance(value, str) else value)))' \
    "$work/$1-image.json" "$2"
}
server_command="$(declared runtime Entrypoint) $(declared runtime Cmd)"
health_command=$(declared runtime Healthcheck)
server_user=$(declared runtime User)
gateway_command=$(declared gateway Entrypoint)
gateway_env=$(declared gateway Env)  # chroot does not apply the image's ENV: passed by hand.
gateway_user=$(declared gateway User)
echo "server:      $server_command (user $server_user)"
echo "healthcheck: $health_command"
echo "gateway:     $gateway_command (user $gateway_user)"
[ -n "$health_command" ] || { echo "check: the runtime image has no HEALTHCHECK" >&2; exit 1; }
[ "$server_user" != "root" ] && [ -n "$server_user" ] || { echo "check: server runs as root" >&2; exit 1; }

# The mounted secret: a test CA's certificates, tokens and principals at /etc/rsp-tls, owned
# by each image's user.
rm -rf "$work/tls"
"$root/scripts/make-certs.sh" "$work/tls" > /dev/null
for target in runtime gateway; do
  rm -rf "$work/$target/etc/rsp-tls"
  cp -r "$work/tls" "$work/$target/etc/rsp-tls"
done
chown -R 10001:10001 "$work/runtime/etc/rsp-tls"
chown -R 10002:10002 "$work/gateway/etc/rsp-tls"

step "run in chroot: server (TLS), health check, one session direct and through the gateway"
export work server_command health_command server_user gateway_command gateway_user gateway_env
unshare --net --mount --pid --fork bash -euo pipefail -c '
  ip link set lo up
  for fs in "$work/runtime" "$work/gateway"; do
    mount -t proc proc "$fs/proc"
    mount --rbind /dev "$fs/dev"
  done
  in_image() { fs=$1 user=$2; shift 2; chroot --userspec="$user:$user" "$fs" env HOME=/ "$@"; }
  eval "in_image \"\$work/runtime\" \"\$server_user\" $server_command" > "$work/server.log" 2>&1 &
  healthy=0
  for attempt in $(seq 50); do
    if eval "in_image \"\$work/runtime\" \"\$server_user\" $health_command"; then healthy=1; break; fi
    sleep 0.2
  done
  [ "$healthy" = 1 ] || { echo "check: the HEALTHCHECK never passed"; cat "$work/server.log"; exit 1; }
  as_writer="--tls-ca /etc/rsp-tls/ca.pem --token-file /etc/rsp-tls/writer.token"
  in_image "$work/runtime" "$server_user" rsp-eval --server 127.0.0.1:50051 $as_writer --laps 1 \
    --session-id direct --json /tmp/direct.json | tail -n 4
  eval "in_image \"\$work/gateway\" \"\$gateway_user\" env $gateway_env \
    RSP_GATEWAY_LISTEN=127.0.0.1:8443 RSP_BACKENDS=127.0.0.1:50051 $gateway_command" \
    > "$work/gateway.log" 2>&1 &
  for attempt in $(seq 50); do
    in_image "$work/runtime" "$server_user" rsp-health --server 127.0.0.1:8443 \
      --tls-ca /etc/rsp-tls/ca.pem >/dev/null 2>&1 && break
    sleep 0.2
  done
  in_image "$work/runtime" "$server_user" rsp-eval --server 127.0.0.1:8443 $as_writer --laps 1 \
    --session-id via-gateway --json /tmp/gateway.json | tail -n 4
  # The figures of the final estimate (the trajectory scores depend on how the watcher was
  # conflated, so they may differ between two runs of the same data).
  figures="\"(final_error_m|landmark_rmse_m|landmarks_mapped|observations|matched_observations)\""
  direct=$(grep -E -o "$figures: *[0-9.e+-]*" "$work/runtime/tmp/direct.json")
  routed=$(grep -E -o "$figures: *[0-9.e+-]*" "$work/runtime/tmp/gateway.json")
  [ -n "$direct" ] && [ "$direct" = "$routed" ] \
    || { echo "check: direct and gateway runs differ:"; echo "$direct"; echo "$routed"; exit 1; }
  echo "direct and through the gateway: the same figures ($(echo $direct | tr "\n" " "))"
'
step "docker/check.sh passed"
