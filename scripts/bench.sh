#!/usr/bin/env bash
# Speed of the per-frame pipeline, against a baseline revision, in one table.
#
#   scripts/bench.sh [BASELINE_REV]      (default: main)
#
# Builds this checkout (Release) in build-bench/current and BASELINE_REV in a git worktree under
# build-bench/ (build-bench/base-src, built in build-bench/base). The baseline is built with this
# checkout's benchmark programs (core/core_benchmark.cc, core/filters_benchmark.cc,
# sim/render_benchmark.cc, core/testing/stage_main.h copied over its own), so both sides run the
# same fixtures. For every stage it prints:
#   - instructions per call, from callgrind (valgrind --tool=callgrind, counting only the
#     measured calls: core/testing/stage_main.h); deterministic, whatever the machine's load;
#   - the Google Benchmark median (CPU time) of the same stage;
# for the baseline and this checkout, with the ratio baseline / current (above 1: faster now).
#
# Environment: BENCH_ITERATIONS (measured calls under callgrind, default 5), BENCH_REPETITIONS
# (benchmark repetitions for the medians, default 5), BENCH_STAGES (a regex on the stage names,
# default all), BENCH_SKIP_BUILD=1 (reuse the builds), BENCH_NICE (default 5).
# Needs valgrind and the packages of scripts/bootstrap.sh.
set -euo pipefail

usage() {
  sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'
}
case "${1:-}" in
  -h | --help)
    usage
    exit 0
    ;;
esac

BASE_REV="${1:-main}"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$ROOT/build-bench"
ITER="${BENCH_ITERATIONS:-5}"
REPS="${BENCH_REPETITIONS:-5}"
STAGES_RE="${BENCH_STAGES:-.}"
NICE="${BENCH_NICE:-5}"
JOBS="${BENCH_JOBS:-2}"

command -v valgrind >/dev/null || {
  echo "bench.sh: valgrind is not installed (apt-get install valgrind)" >&2
  exit 1
}
BASE_SHA="$(git -C "$ROOT" rev-parse --verify --quiet "$BASE_REV^{commit}")" || {
  echo "bench.sh: '$BASE_REV' is not a git revision of $ROOT" >&2
  exit 1
}
mkdir -p "$OUT"

TARGETS=(panoloc_core_benchmark panoloc_filters_benchmark panoloc_sim_benchmark)
LAUNCHER=()
if command -v ccache >/dev/null; then
  export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$ROOT}"
  LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi

build() {  # build SRC_DIR BUILD_DIR
  echo "bench.sh: building $1 in $2 (Release)" >&2
  cmake -S "$1" -B "$2" -G Ninja -DCMAKE_BUILD_TYPE=Release "${LAUNCHER[@]}" >"$2.cmake.log" 2>&1 ||
    { cat "$2.cmake.log" >&2; exit 1; }
  nice -n "$NICE" cmake --build "$2" -j "$JOBS" --target "${TARGETS[@]}" >"$2.build.log" 2>&1 ||
    { tail -40 "$2.build.log" >&2; exit 1; }
}

if [[ "${BENCH_SKIP_BUILD:-0}" != 1 ]]; then
  # The baseline: a detached worktree at BASE_REV with this checkout's benchmark programs.
  if [[ -d "$OUT/base-src" ]]; then
    git -C "$OUT/base-src" checkout --quiet --force --detach "$BASE_SHA"
  else
    git -C "$ROOT" worktree add --quiet --force --detach "$OUT/base-src" "$BASE_SHA"
  fi
  for f in core/core_benchmark.cc core/filters_benchmark.cc sim/render_benchmark.cc \
    core/testing/stage_main.h; do
    cp "$ROOT/$f" "$OUT/base-src/$f"
  done
  build "$OUT/base-src" "$OUT/base"
  build "$ROOT" "$OUT/current"
fi

# stage | program | benchmark filter (anchored) | what it is
STAGES=(
  "segment|core|BM_SegmentFrame|colour segmentation, 416 x 320"
  "sector_features|core|BM_SectorFeatures|sector features (image to sectors)"
  "match_one|core|BM_MatchOneModel|one-spot match"
  "paper_frame_1|core|BM_FrameAgainstSpots/1|whole frame, paper's method, 1 spot"
  "paper_frame_4|core|BM_FrameAgainstSpots/4|whole frame, paper's method, 4 spots"
  "paper_frame_20|core|BM_FrameAgainstSpots/20|whole frame, paper's method, 20 spots"
  "mcl_update_parallax_4|filters|BM_MclUpdateParallax/500/4/0|MCL update, parallax, 500 particles, 4 spots"
  "mcl_update_parallax_20|filters|BM_MclUpdateParallax/500/20/0|MCL update, parallax, 500 particles, 20 spots"
  "heading_filter|filters|BM_HeadingFilterPredictUpdate|heading filter predict + update"
  "daemon_localization_1|core|BM_DaemonLocalization/1|daemon's localization (mcl), 1 spot"
  "daemon_localization_4|core|BM_DaemonLocalization/4|daemon's localization (mcl), 4 spots"
  "daemon_localization_20|core|BM_DaemonLocalization/20|daemon's localization (mcl), 20 spots"
  "daemon_frame_1|core|BM_DaemonFrame/1|daemon's whole frame, 1 spot"
  "daemon_frame_4|core|BM_DaemonFrame/4|daemon's whole frame, 4 spots"
  "daemon_frame_20|core|BM_DaemonFrame/20|daemon's whole frame, 20 spots"
  "render_living_room|sim|RenderFrame/living_room|fake robot's render, living_room"
  "render_robocup_field|sim|RenderFrame/robocup_field|fake robot's render, robocup_field"
)

program() {  # program BUILD_DIR core|filters|sim
  case "$2" in
    core) echo "$1/core/panoloc_core_benchmark" ;;
    filters) echo "$1/core/panoloc_filters_benchmark" ;;
    sim) echo "$1/sim/panoloc_sim_benchmark" ;;
  esac
}

instructions() {  # instructions BUILD_DIR PROG STAGE -> instructions per call
  local prog out
  prog="$(program "$1" "$2")"
  out="$(mktemp "$OUT/callgrind.XXXXXX")"
  nice -n "$NICE" valgrind --tool=callgrind --callgrind-out-file="$out" --collect-atstart=no \
    --toggle-collect='*RunStageMeasured*' "$prog" --stage="$3" --stage_iterations="$ITER" \
    >/dev/null 2>&1 || { echo "bench.sh: callgrind failed for $3 ($prog)" >&2; rm -f "$out"; echo nan; return; }
  awk -v n="$ITER" '/^(summary|totals):/ {t = $2} END {printf "%.0f", t / n}' "$out"
  rm -f "$out"
}

median_us() {  # median_us BUILD_DIR PROG FILTER -> median CPU time in microseconds
  local prog
  prog="$(program "$1" "$2")"
  nice -n "$NICE" "$prog" --benchmark_filter="^$3\$" --benchmark_repetitions="$REPS" \
    --benchmark_report_aggregates_only=true --benchmark_format=csv 2>/dev/null |
    awk -F, '$1 ~ /_median"?$/ {
      t = $4; u = $5; gsub(/"/, "", u)
      if (u == "ns") t /= 1000; else if (u == "ms") t *= 1000; else if (u == "s") t *= 1e6
      printf "%.1f", t; found = 1 }
      END { if (!found) printf "nan" }'
}

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (a + 0 > 0 && b + 0 > 0) printf "%.2f", a / b; else printf "-" }'; }
mega() { awk -v a="$1" 'BEGIN { if (a == "nan") printf "nan"; else if (a >= 1e6) printf "%.2f M", a / 1e6; else printf "%.1f k", a / 1e3 }'; }

echo
echo "Baseline $BASE_REV ($(git -C "$ROOT" rev-parse --short "$BASE_SHA")) against this checkout ($(git -C "$ROOT" rev-parse --short HEAD)$(git -C "$ROOT" diff --quiet HEAD -- . 2>/dev/null || echo ', with uncommitted changes')); $ITER calls under callgrind, medians of $REPS repetitions, nice $NICE."
echo
echo "| stage | instructions, baseline | instructions, now | ratio | median, baseline | median, now | ratio |"
echo "|---|---|---|---|---|---|---|"
for row in "${STAGES[@]}"; do
  IFS='|' read -r stage prog filter what <<<"$row"
  [[ "$stage" =~ $STAGES_RE ]] || continue
  ib="$(instructions "$OUT/base" "$prog" "$stage")"
  ic="$(instructions "$OUT/current" "$prog" "$stage")"
  mb="$(median_us "$OUT/base" "$prog" "$filter")"
  mc="$(median_us "$OUT/current" "$prog" "$filter")"
  echo "| $what (\`$stage\`) | $(mega "$ib") | $(mega "$ic") | $(ratio "$ib" "$ic") | $mb us | $mc us | $(ratio "$mb" "$mc") |"
done
