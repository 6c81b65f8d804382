#!/usr/bin/env bash
# Configures panoloc once per configure option (docs/deploy.md, "Configure options") into
# throwaway build trees, without building: every option must configure, and the combinations
# that cannot work must stop with a message naming the problem.
#   bash deploy/check_configure.sh SOURCE_DIR [CMAKE_GENERATOR]
set -uo pipefail
src=${1:?usage: check_configure.sh SOURCE_DIR [GENERATOR]}
generator=${2:-Ninja}
work=$(mktemp -d "${TMPDIR:-/tmp}/panoloc-configure-XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0
n=0

# check NAME EXPECT(ok|fail) [MESSAGE] -- CMAKE_ARGS...
check() {
  local name=$1 expect=$2 message="" log
  shift 2
  if [ "$1" != "--" ]; then message=$1; shift; fi
  shift
  n=$((n + 1))
  log="$work/$n.log"
  if cmake -S "$src" -B "$work/$n" -G "$generator" "$@" >"$log" 2>&1; then
    got=ok
  else
    got=fail
  fi
  if [ "$got" != "$expect" ]; then
    echo "FAIL $name: configure ${got}ed, expected $expect ($*)"
    tail -n 20 "$log" | sed 's/^/    /'
    failures=$((failures + 1))
  elif [ -n "$message" ] && ! grep -q "$message" "$log"; then
    echo "FAIL $name: the output does not say '$message'"
    tail -n 20 "$log" | sed 's/^/    /'
    failures=$((failures + 1))
  elif grep -q "CMake Warning" "$log" && [ "$expect" = ok ]; then
    echo "FAIL $name: configured with warnings"
    grep -A5 "CMake Warning" "$log" | sed 's/^/    /'
    failures=$((failures + 1))
  else
    echo "ok   $name"
  fi
  rm -rf "$work/$n"
}

check "default" ok -- -DCMAKE_BUILD_TYPE=Release
check "PANOLOC_BUILD_TESTS=OFF" ok -- -DPANOLOC_BUILD_TESTS=OFF
check "PANOLOC_BUILD_BENCHMARKS=OFF" ok -- -DPANOLOC_BUILD_BENCHMARKS=OFF
check "tests and benchmarks OFF" ok -- -DPANOLOC_BUILD_TESTS=OFF -DPANOLOC_BUILD_BENCHMARKS=OFF
check "PANOLOC_MODULES=core" ok -- "-DPANOLOC_MODULES=core"
check "PANOLOC_MODULES=core;tools" ok -- "-DPANOLOC_MODULES=core;tools"
check "PANOLOC_MODULES=core;proto;storage (arm64 script)" ok -- "-DPANOLOC_MODULES=core;proto;storage"
check "PANOLOC_MODULES=core;proto;storage;tests" ok -- "-DPANOLOC_MODULES=core;proto;storage;tests"
check "PANOLOC_MODULES without tools and tests" ok -- \
  "-DPANOLOC_MODULES=core;proto;storage;sim;daemon;client"
check "PANOLOC_MODULES=core;proto;client;tests" ok -- "-DPANOLOC_MODULES=core;proto;client;tests"
check "PANOLOC_MODULES missing a needed module" fail "module 'daemon' needs 'storage'" -- \
  "-DPANOLOC_MODULES=core;proto;sim;daemon"

check "PANOLOC_SANITIZE=ON" ok -- -DPANOLOC_SANITIZE=ON -DPANOLOC_BUILD_BENCHMARKS=OFF
check "PANOLOC_SANITIZE_THREAD=ON" ok -- -DPANOLOC_SANITIZE_THREAD=ON
check "both sanitizers" fail "cannot be combined" -- -DPANOLOC_SANITIZE=ON -DPANOLOC_SANITIZE_THREAD=ON
check "PANOLOC_WERROR=ON" ok -- -DPANOLOC_WERROR=ON
check "install prefix /usr, sysconfdir /etc" ok -- -DCMAKE_INSTALL_PREFIX=/usr \
  -DCMAKE_INSTALL_SYSCONFDIR=/etc
if command -v aarch64-linux-gnu-g++ >/dev/null && [ -f /usr/lib/aarch64-linux-gnu/libprotobuf.so ]; then
  check "arm64 toolchain (core;proto;storage)" ok -- \
    -DCMAKE_TOOLCHAIN_FILE="$src/cmake/toolchains/aarch64-linux-gnu.cmake" \
    "-DPANOLOC_MODULES=core;proto;storage"
else
  echo "skip arm64 toolchain: no aarch64-linux-gnu-g++ or arm64 libraries (scripts/cross-arm64.sh)"
fi

if [ $failures -ne 0 ]; then
  echo "check_configure: $failures of $n configurations wrong"
  exit 1
fi
echo "check_configure: all $n configurations as expected"
