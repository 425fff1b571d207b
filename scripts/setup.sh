#!/usr/bin/env bash
# Installs every build and test dependency of RSP from Debian packages.
# Idempotent: when everything is already installed it prints one line and exits.
#   --build-only  only what building the binaries needs (the container image's build stage)
#   --containers  also what docker/check.sh needs: podman, buildah, debootstrap, iproute2
#   --mrpt        also MRPT's SLAM library, for bench/mrpt_compare_bench only (about 250
#                 packages; never needed by the service, the tests or CI)
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libboost-dev libboost-system-dev
  libprotobuf-dev protobuf-compiler
  libgrpc++-dev libgrpc-dev protobuf-compiler-grpc
  libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev
  libcli11-dev nlohmann-json3-dev libssl-dev
  libceres-dev libzstd-dev
)
# Tests, benchmarks, plots and the gateway (nginx) tests.
# clang and its runtime (libFuzzer) for the fuzz stage; chromium for the web viewer's test.
tools=(libbenchmark-dev python3-matplotlib python3-yaml nginx clang-format git clang
  libclang-rt-14-dev openssl chromium)
case "${1:-}" in
  "") packages+=("${tools[@]}") ;;
  --build-only) ;;
  --containers) packages+=("${tools[@]}" podman buildah debootstrap iproute2) ;;
  --mrpt) packages+=("${tools[@]}" libmrpt-slam-dev) ;;
  *)
    echo "usage: $0 [--build-only | --containers | --mrpt]" >&2
    exit 2
    ;;
esac

missing=()
for package in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
    || missing+=("$package")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

echo "setup: installing ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done"
