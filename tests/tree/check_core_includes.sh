#!/usr/bin/env bash
# Fails when core/ includes anything but core/ headers, Eigen, the C++ standard library, or
# (in its tests and benchmarks only) GoogleTest and Google Benchmark. core/ is the algorithm:
# no I/O libraries, threads, clocks or protobuf.
# Usage: check_core_includes.sh SOURCE_DIR
set -euo pipefail
cd "$1/core"
status=0
while IFS= read -r line; do
  file=${line%%:*}
  header=$(sed -E 's/^[^#]*#include[[:space:]]*[<"]([^>"]+)[>"].*/\1/' <<<"${line#*:}")
  case "$header" in
    core/*) continue ;;
    Eigen/*) continue ;;
  esac
  case "$file" in
    *_test.cc|*_benchmark.cc)
      case "$header" in gtest/*|gmock/*|benchmark/*) continue ;; esac ;;
  esac
  # The standard library: a bare name without a dot or slash (<vector>, <cmath>, <numbers>).
  if [[ "$header" =~ ^[a-z_0-9]+$ ]]; then
    case "$header" in
      thread|mutex|condition_variable|future|chrono|fstream|filesystem|iostream|cstdio)
        # Tests and benchmarks may print; the library may not do I/O or use threads or clocks.
        case "$file" in *_test.cc|*_benchmark.cc|testing/*|*_demo.cc) continue ;; esac
        echo "core/$file includes <$header>: core has no threads, clocks or I/O" >&2
        status=1 ;;
    esac
    continue
  fi
  echo "core/$file includes \"$header\": core may include only core/, Eigen and the standard library" >&2
  status=1
done < <(grep -rn --include='*.h' --include='*.cc' -E '^[[:space:]]*#[[:space:]]*include' . | sed -E 's#^\./##; s#:[0-9]+:#:#')
if [ $status -eq 0 ]; then echo "check_core_includes: core/ includes only core/, Eigen and std"; fi
exit $status
