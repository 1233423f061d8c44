#!/usr/bin/env bash
# The test command: set up a fresh Debian 12 machine (packages + build), then
# run the whole GoogleTest suite through ctest. Extra arguments go to ctest.
set -euo pipefail
repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${FLEETMAP_BUILD_DIR:-"$repo_root/build"}
"$repo_root/tools/setup.sh"
ctest --test-dir "$build_dir" --output-on-failure --parallel "$(nproc)" "$@"
