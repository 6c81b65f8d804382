#!/usr/bin/env bash
# Installs panoloc's build and run dependencies from Debian 12 packages.
# Does nothing (and needs no network) when everything is already present.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config clang-format
  libeigen3-dev
  libboost-dev libboost-program-options-dev
  libprotobuf-dev protobuf-compiler
  libsqlite3-dev
  # TLS for the API and the web page beyond loopback (Boost.Asio SSL)
  libssl-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libpng-dev libjpeg-dev
  nlohmann-json3-dev
  # discovery: panolocd announces itself through the Avahi daemon (mDNS/DNS-SD)
  libavahi-client-dev
  python3 python3-matplotlib
  python3-opencv python3-protobuf
  # scripts/package.sh (cpack -G DEB runs dpkg-shlibdeps and file) and its test (useradd,
  # deb-systemd-helper)
  dpkg-dev file passwd init-system-helpers
  # scripts/bench.sh (instruction counts)
  valgrind
  # the web page test (headless)
  chromium
  # the fuzz targets' libFuzzer build (scripts/fuzz.sh)
  clang libclang-rt-14-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "bootstrap: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "bootstrap: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "bootstrap: done"
