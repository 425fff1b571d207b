#!/usr/bin/env bash
# Rewrites docs/config.md from proto/rsp/v1/rsp.proto and core's options (rsp_config_doc).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
cmake --build "$build" --target rsp_config_doc >/dev/null
"$build/proto/rsp_config_doc" "$build/proto/rsp_with_comments.pb" > "$root/docs/config.md"
echo "docs/config.md written"
