#!/usr/bin/env bash
# Fails when a tracked file speaks of the project's development history instead of the product:
# numbered stops and issues, stops as a time line, what was tried, versions of the code base.
# Docs, help texts, JSON keys, code comments and test names say what the software does and why;
# history lives in the commit messages. Prints FILE:LINE: TEXT for every hit.
# Usage: check_history.sh SOURCE_DIR
set -euo pipefail
cd "$1"
self="tests/tree/check_history.sh"
selftest="tests/tree/check_history_test.sh"

# One extended regular expression per kind of history (grep -P, case-insensitive).
patterns=(
  # A numbered stop or issue, also with '#', a range, a possessive or fused into a test name;
  # not a number with a unit after it (a distance or a time the robot stops at).
  '\b(stop|stops|issue|issues)[ _#-]?#?[0-9]+(?![0-9.,]*[ ]?(m|cm|mm|s|ms|deg|degrees|metres|meters|seconds|frames|times|steps|spots|trials|updates)\b)(?!\.[0-9])'
  # Stops as a time line: an earlier, previous or this one, since or until one.
  '\b(earlier|previous|later|former|this) stops?\b(?! (the|a|an|it|its|when|if|at|after|before|on|and|or|walking|turning|moving)\b)'
  '\b(since|until|before|after|as of|from|at) (this |that |the last |the previous )?(stop|issue)\b'
  # What was tried, and when.
  '\b(tried at|was tried|were tried|tried then|tried earlier|tried and not kept)\b'
  # Versions of the code base rather than of an interface.
  '\bnew in (stop|issue|this (stop|build|version|change))\b'
  '\b(this|an earlier|the previous|the old|stop [0-9]+.s) build.s\b'
  '\bused to be\b'
)
joined=$(IFS='|'; echo "${patterns[*]}")

if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files)
else
  mapfile -t files < <(find . -type f -not -path './.git/*' -not -path './build*' | sed 's|^\./||')
fi
targets=()
for f in "${files[@]}"; do
  [ "$f" = "$self" ] || [ "$f" = "$selftest" ] || [ ! -f "$f" ] || targets+=("$f")
done
if [ ${#targets[@]} -eq 0 ]; then
  echo "check_history: no files found under $1" >&2
  exit 1
fi

# -I skips binary files (images), -n prints the line number, -H the file name.
hits=$(printf '%s\0' "${targets[@]}" | xargs -0 grep -InHiP -- "$joined" || true)
if [ -n "$hits" ]; then
  count=$(printf '%s\n' "$hits" | wc -l)
  echo "check_history: $count lines speak of development history (say what the software does and" >&2
  echo "why; history belongs in commit messages):" >&2
  printf '%s\n' "$hits" >&2
  exit 1
fi
echo "check_history: ${#targets[@]} files, no development history"
