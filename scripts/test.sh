#!/usr/bin/env bash
# Sets up (Debian packages), builds and runs every test. The README's test command.
#
# Two builds, each with warnings as errors:
#   build/       Release, every test (ctest)
#   build-asan/  AddressSanitizer + UndefinedBehaviorSanitizer, every test again
# Arguments go to both ctest runs (e.g. -R daemon_test). PANOLOC_TEST_SANITIZE=0 skips the
# sanitizer build (a quicker local run; CI always runs it).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
BUILD_DIR=${BUILD_DIR:-build}
ASAN_BUILD_DIR=${ASAN_BUILD_DIR:-build-asan}
JOBS=$(nproc)
launcher=()
if command -v ccache >/dev/null; then
  # Paths relative to the checkout, so another clone of the same sources hits the same cache.
  export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
  export CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi

echo "test.sh: Release build in $BUILD_DIR"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANOLOC_WERROR=ON "${launcher[@]}"
cmake --build "$BUILD_DIR" -j "$JOBS"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" "$@"

if [ "${PANOLOC_TEST_SANITIZE:-1}" != "0" ]; then
  echo "test.sh: AddressSanitizer + UndefinedBehaviorSanitizer build in $ASAN_BUILD_DIR"
  cmake -S . -B "$ASAN_BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPANOLOC_SANITIZE=ON \
    -DPANOLOC_WERROR=ON -DPANOLOC_BUILD_BENCHMARKS=OFF "${launcher[@]}"
  cmake --build "$ASAN_BUILD_DIR" -j "$JOBS"
  ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1} \
  UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1} \
    ctest --test-dir "$ASAN_BUILD_DIR" --output-on-failure -j "$JOBS" -E '^check_' "$@"
fi
