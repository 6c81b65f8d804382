#!/usr/bin/env bash
# Runs the libFuzzer targets (fuzz/) for a long time: builds them with clang, libFuzzer, ASan
# and UBSan in build-fuzz/, copies the seed corpus to build-fuzz/fuzz-work/, and runs each
# target in turn for SECONDS (default 3600) seconds. Stops at the first crash; the input that
# crashed is left in build-fuzz/fuzz-work/ (crash-*, leak-*, timeout-*).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     e.g. scripts/fuzz.sh 36000 frame_fuzzer
#
# FUZZ_RUNS=N also stops each target after N executions (whichever comes first). A target fails
# when libFuzzer exits non-zero (a crash, a sanitizer report, a leak, a timeout, out of memory).
#
# Needs clang and libclang-rt-14-dev (scripts/bootstrap.sh installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-3600}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(frame_fuzzer request_fuzzer spot_file_fuzzer config_fuzzer world_fuzzer link_fuzzer
           image_fuzzer manifest_fuzzer)
fi
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ "${launcher[@]}" \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DPANOLOC_BUILD_BENCHMARKS=OFF -DPANOLOC_BUILD_TESTS=OFF \
  -DPANOLOC_MODULES="core;proto;storage;sim;daemon;client;tools;fuzz"
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]}"
work=build-fuzz/fuzz-work
mkdir -p "$work"
for t in "${targets[@]}"; do
  corpus=${t%_fuzzer}
  mkdir -p "$work/$corpus"
  cp -n fuzz/corpus/"$corpus"/* "$work/$corpus/" 2>/dev/null || true
  runs=()
  if [ -n "${FUZZ_RUNS:-}" ]; then runs=(-runs="$FUZZ_RUNS"); fi
  echo "fuzz.sh: $t for $seconds s${FUZZ_RUNS:+ or $FUZZ_RUNS runs} (corpus $work/$corpus)"
  status=0
  (cd "$work" && "../fuzz/$t" -max_total_time="$seconds" "${runs[@]}" -print_final_stats=1 \
      -artifact_prefix="$t-" "$corpus") > "$work/$t.log" 2>&1 || status=$?
  # libFuzzer's and the sanitizers' lines (not protobuf's own about a peer's bad UTF-8).
  grep -E "stat::|Done|==ERROR|ERROR: libFuzzer|runtime error|SUMMARY|crash-|leak-|timeout-|oom-" \
      "$work/$t.log" | grep -v libprotobuf || true
  if [ "$status" -ne 0 ]; then
    echo "fuzz.sh: $t found a problem (exit status $status); see $work/$t.log" >&2
    exit 1
  fi
done
echo "fuzz.sh: no crash"
