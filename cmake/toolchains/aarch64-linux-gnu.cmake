# Cross-compiling panoloc for 64-bit ARM Linux (a robot's computer) on a Debian x86-64 host, with
# Debian's cross compilers (crossbuild-essential-arm64) and arm64 libraries installed beside the
# host's by multiarch (`dpkg --add-architecture arm64`; scripts/cross-arm64.sh does both).
#   cmake -S . -B build-arm64 -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu.cmake
# Programs that run at build time (protoc) are the host's; libraries and headers are arm64's.
# Tests (ctest) run under qemu-aarch64 when it is installed (qemu-user or qemu-user-static).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
# Debian's multiarch layout: arm64 libraries in /usr/lib/aarch64-linux-gnu, their CMake package
# files in /usr/lib/aarch64-linux-gnu/cmake; architecture-independent headers in /usr/include.
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(PKG_CONFIG_EXECUTABLE aarch64-linux-gnu-pkg-config CACHE FILEPATH "pkg-config for arm64")
# The arm64 dynamic loader and libc come from libc6:arm64 (multiarch), so qemu needs no -L.
find_program(PANOLOC_QEMU_AARCH64 NAMES qemu-aarch64 qemu-aarch64-static)
if(PANOLOC_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${PANOLOC_QEMU_AARCH64})
endif()
