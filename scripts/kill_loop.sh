#!/usr/bin/env bash
# Kills panolocd with SIGKILL N times (default 1000) during imports, renames and forgets and
# checks after each restart that no acknowledged change was lost (tests/kill_loop_test.cc).
#   scripts/kill_loop.sh [N] [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
kills=${1:-1000}
build=${2:-build}
cmake --build "$build" --target kill_loop_test panolocd
PANOLOC_KILLS=$kills "$build/tests/kill_loop_test"
