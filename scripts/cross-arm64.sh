#!/usr/bin/env bash
# Cross-builds panoloc's core and storage (with their tests) and the core benchmarks for arm64
# (aarch64) on a Debian 12 x86-64 host, then runs the tests and the benchmarks under qemu-aarch64.
# docs/deploy.md ("arm64") says what it covers and how long it takes.
#
#   bash scripts/cross-arm64.sh            # installs what it needs (root or sudo), builds, runs
#   PANOLOC_CROSS_INSTALL=0 ...             # only build and run (the packages are present)
#
# Environment: BUILD_DIR (default build-arm64), JOBS (default 1), PANOLOC_CROSS_TIMEOUT (seconds
# for the whole run after the installation, default none: `timeout` stops it, exit status 124).
# Installs from Debian: crossbuild-essential-arm64, qemu-user-static, the host's protoc, and the
# arm64 libraries core and storage need (multiarch: `dpkg --add-architecture arm64`).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build-arm64}
JOBS=${JOBS:-1}

HOST_PACKAGES=(crossbuild-essential-arm64 qemu-user-static protobuf-compiler cmake ninja-build
               libeigen3-dev)
ARM64_PACKAGES=(libc6-dev:arm64 libstdc++-12-dev:arm64 libprotobuf-dev:arm64
                libsqlite3-dev:arm64 libgtest-dev:arm64 libgmock-dev:arm64
                libbenchmark-dev:arm64)

if [ "${PANOLOC_CROSS_INSTALL:-1}" != "0" ]; then
  missing=()
  for p in "${HOST_PACKAGES[@]}" "${ARM64_PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
  if [ ${#missing[@]} -gt 0 ]; then
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    export DEBIAN_FRONTEND=noninteractive
    if ! dpkg --print-foreign-architectures | grep -qx arm64; then
      echo "cross-arm64: adding the arm64 architecture to dpkg"
      $SUDO dpkg --add-architecture arm64
    fi
    # Other apt runs on a shared machine: wait for the dpkg lock rather than fail.
    echo "cross-arm64: installing ${missing[*]}"
    $SUDO apt-get -o DPkg::Lock::Timeout=600 update -qq
    $SUDO apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends "${missing[@]}"
  fi
fi

run() {
  if [ -n "${PANOLOC_CROSS_TIMEOUT:-}" ]; then
    timeout "$PANOLOC_CROSS_TIMEOUT" "$@"
  else
    "$@"
  fi
}

start=$(date +%s)
launcher=()
if command -v ccache >/dev/null; then
  export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi
echo "cross-arm64: configuring $BUILD_DIR (core, proto, storage; tests and benchmarks)"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANOLOC_WERROR=ON \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/cmake/toolchains/aarch64-linux-gnu.cmake" \
  "-DPANOLOC_MODULES=core;proto;storage" "${launcher[@]}"
if ! grep -q '^PANOLOC_QEMU_AARCH64:FILEPATH=/' "$BUILD_DIR/CMakeCache.txt"; then
  echo "cross-arm64: qemu-aarch64 not found (install qemu-user-static)" >&2
  exit 1
fi
echo "cross-arm64: building with -j$JOBS"
run cmake --build "$BUILD_DIR" -j "$JOBS"
built=$(date +%s)
file "$BUILD_DIR/core/panoloc_core_benchmark" 2>/dev/null || true

echo "cross-arm64: running the tests under qemu-aarch64"
# The benchmarks run even when a test fails; the exit status says it at the end.
tests_rc=0
run ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" || tests_rc=$?
tested=$(date +%s)

qemu=$(sed -n 's/^PANOLOC_QEMU_AARCH64:FILEPATH=//p' "$BUILD_DIR/CMakeCache.txt")
for b in panoloc_core_benchmark panoloc_filters_benchmark; do
  echo "cross-arm64: $b under qemu-aarch64"
  run "$qemu" "$BUILD_DIR/core/$b" --benchmark_min_time=0.01
done
done_at=$(date +%s)
result=ok
if [ $tests_rc -ne 0 ]; then result="TESTS FAILED (ctest exit status $tests_rc)"; fi
echo "cross-arm64: $result: build $((built - start)) s, tests $((tested - built)) s," \
     "benchmarks $((done_at - tested)) s (-j$JOBS)"
exit $tests_rc
