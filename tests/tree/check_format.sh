#!/usr/bin/env bash
# Fails when a tracked C++ file is not formatted by the project's .clang-format.
# Usage: check_format.sh SOURCE_DIR   (fix with: git ls-files '*.cc' '*.h' | xargs clang-format -i)
set -euo pipefail
cd "$1"
if ! command -v clang-format >/dev/null; then
  echo "check_format: clang-format not found (scripts/bootstrap.sh installs it)" >&2
  exit 1
fi
mapfile -t files < <(git ls-files '*.cc' '*.h' 2>/dev/null || find . -name '*.cc' -o -name '*.h' | grep -v '^./build')
if [ ${#files[@]} -eq 0 ]; then
  echo "check_format: no C++ files found under $1" >&2
  exit 1
fi
bad=()
for f in "${files[@]}"; do
  if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then bad+=("$f"); fi
done
if [ ${#bad[@]} -ne 0 ]; then
  echo "check_format: ${#bad[@]} of ${#files[@]} files are not clang-formatted:" >&2
  printf '  %s\n' "${bad[@]}" >&2
  echo "fix: clang-format -i ${bad[*]}" >&2
  exit 1
fi
echo "check_format: ${#files[@]} files formatted"
