cmake_minimum_required(VERSION 3.22)
project(panoloc VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(PANOLOC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(PANOLOC_SANITIZE_THREAD "Build with ThreadSanitizer (not with PANOLOC_SANITIZE)" OFF)
option(PANOLOC_BUILD_TESTS "Build the unit and integration tests" ON)
option(PANOLOC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(PANOLOC_WERROR "Treat compiler warnings as errors (CI builds)" OFF)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(PANOLOC_WERROR)
  add_compile_options(-Werror)
endif()
if(PANOLOC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(PANOLOC_SANITIZE_THREAD)
  if(PANOLOC_SANITIZE)
    message(FATAL_ERROR "PANOLOC_SANITIZE_THREAD and PANOLOC_SANITIZE cannot be combined: "
                        "ThreadSanitizer does not run with AddressSanitizer; use two build trees")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PanolocHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

if(PANOLOC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()
if(PANOLOC_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# Modules, in dependency order (ARCHITECTURE.md). A folder joins the build when it has content.
# PANOLOC_MODULES limits the build to some of them (e.g. "core;tools" while hacking on core).
set(PANOLOC_MODULES "core;proto;storage;sim;daemon;client;tools;tests" CACHE STRING
    "Modules to build, in dependency order")
foreach(module ${PANOLOC_MODULES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
