#!/usr/bin/env bash
# Sets up (Debian packages), builds and runs the main demo. The README's run command.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$(nproc)"
# The whole system on one machine: panolocd with the fake robot, driven by the real client.
exec "$BUILD_DIR/bin/panoloc" demo "$@"
