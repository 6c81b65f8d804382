#!/usr/bin/env bash
# Builds the Debian package of panoloc (deploy/package.cmake; docs/deploy.md, "Install the
# package") and prints its path.
#
#   bash scripts/package.sh                      # configures and builds build-package/ (Release)
#   bash scripts/package.sh --build-dir build    # packages an existing build tree (builds first)
#   bash scripts/package.sh --build-dir build --no-build --output /tmp/out
#
# The package is panoloc_VERSION_ARCH.deb in the output directory (default: the build tree).
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=build-package
output=""
do_build=1
while [ $# -gt 0 ]; do
  case "$1" in
    --build-dir) build_dir=${2:?--build-dir needs a directory}; shift 2 ;;
    --output) output=${2:?--output needs a directory}; shift 2 ;;
    --no-build) do_build=0; shift ;;
    -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "package.sh: unknown argument '$1' (try --help)" >&2; exit 1 ;;
  esac
done
for tool in cpack dpkg-deb dpkg-shlibdeps; do
  if ! command -v "$tool" >/dev/null; then
    echo "package.sh: $tool not found (bash scripts/bootstrap.sh installs it)" >&2
    exit 1
  fi
done

if [ ! -f "$build_dir/CPackConfig.cmake" ]; then
  if [ $do_build -eq 0 ]; then
    echo "package.sh: $build_dir is not a configured build tree (no CPackConfig.cmake)" >&2
    exit 1
  fi
  launcher=()
  if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
  echo "package.sh: configuring $build_dir (Release)"
  cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANOLOC_BUILD_TESTS=OFF \
    -DPANOLOC_BUILD_BENCHMARKS=OFF "${launcher[@]}"
fi
if grep -q '^PANOLOC_SANITIZE\(_THREAD\)\?:BOOL=ON' "$build_dir/CMakeCache.txt"; then
  echo "package.sh: $build_dir is a sanitizer build; package a Release build" >&2
  exit 1
fi
if [ $do_build -eq 1 ]; then
  echo "package.sh: building panolocd, panoloc, panoloc-eval in $build_dir"
  targets=(panolocd panoloc)
  if grep -q '^PANOLOC_MODULES:STRING=.*tools' "$build_dir/CMakeCache.txt"; then
    targets+=(panoloc-eval)
  fi
  cmake --build "$build_dir" --target "${targets[@]}"
fi
output=${output:-$build_dir}
mkdir -p "$output"
output=$(cd "$output" && pwd)
echo "package.sh: cpack -G DEB into $output"
(cd "$build_dir" && cpack -G DEB -B "$output" >"$output/cpack.log" 2>&1) || {
  cat "$output/cpack.log" >&2
  exit 1
}
deb=$(ls -t "$output"/panoloc_*.deb | head -n 1)
rm -rf "$output/_CPack_Packages"
echo "$deb"
