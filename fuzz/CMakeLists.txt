# Fuzz targets (docs/security.md, "Fuzzing"). With clang and -fsanitize=fuzzer-no-link in the
# compile flags (scripts/fuzz.sh makes such a build) they link against libFuzzer; otherwise
# against fuzz/standalone_main.cc, which runs the seed corpus and a fixed number of mutations
# of it. Either way `TARGET -runs=N fuzz/corpus/NAME` runs a bounded fuzzing session; the
# ctests (label fuzz) do that and fail on any crash or sanitizer report.
# Inputs per fuzz target in its ctest, as a multiple of each target's own count (a world takes
# milliseconds to build, a frame microseconds): 1 keeps all of them within a few seconds.
set(PANOLOC_FUZZ_SCALE 1 CACHE STRING "Multiplier of the inputs each fuzz ctest runs")

if(CMAKE_CXX_COMPILER_ID MATCHES "Clang" AND CMAKE_CXX_FLAGS MATCHES "fuzzer-no-link")
  set(panoloc_libfuzzer ON)
else()
  set(panoloc_libfuzzer OFF)
  add_library(panoloc_fuzz_main STATIC standalone_main.cc)
endif()

# The tests run on a copy of the seed corpus (libFuzzer adds what it finds to its corpus folder).
file(COPY ${CMAKE_CURRENT_SOURCE_DIR}/corpus DESTINATION ${CMAKE_CURRENT_BINARY_DIR})

function(panoloc_fuzzer name corpus max_len runs)
  math(EXPR runs "${runs} * ${PANOLOC_FUZZ_SCALE}")
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN})
  if(panoloc_libfuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    target_link_libraries(${name} PRIVATE panoloc_fuzz_main)
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  if(PANOLOC_BUILD_TESTS)
    add_test(NAME ${name}
             COMMAND ${name} -runs=${runs} -seed=1 -max_len=${max_len}
                     ${CMAKE_CURRENT_BINARY_DIR}/corpus/${corpus})
    set_tests_properties(${name} PROPERTIES LABELS fuzz TIMEOUT 120)
  endif()
endfunction()

panoloc_fuzzer(frame_fuzzer frame 8192 200000 panoloc_daemon)
panoloc_fuzzer(spot_file_fuzzer spot_file 90000 20000 panoloc_storage)
panoloc_fuzzer(config_fuzzer config 16384 20000 panoloc_daemon)
panoloc_fuzzer(world_fuzzer world 16384 1000 panoloc_sim)
panoloc_fuzzer(link_fuzzer link 65536 200000 panoloc_daemon)
panoloc_fuzzer(image_fuzzer image 65536 50000 panoloc_sim)
find_package(SQLite3 REQUIRED)
panoloc_fuzzer(request_fuzzer request 131072 200 panoloc_daemon panoloc_sim SQLite::SQLite3)
if(TARGET panoloc_panorama_manifest)
  panoloc_fuzzer(manifest_fuzzer manifest 4096 50000 panoloc_panorama_manifest)
endif()
