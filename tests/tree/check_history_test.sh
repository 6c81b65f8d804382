#!/usr/bin/env bash
# Checks check_history.sh itself: it flags each kind of development history and leaves the
# product's own words alone ("stop the body", "STOPPING=1", "Stop()", "stops 0.3 m away").
# Usage: check_history_test.sh SOURCE_DIR
set -euo pipefail
check="$(cd "$1" && pwd)/tests/tree/check_history.sh"
[ -f "$check" ] || { echo "check_history_test: $check not found" >&2; exit 1; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cd "$dir"
git init -q .
cat >bad.md <<'TEXT'
The heading is fitted since stop 16.
Kept for stop 12's commands.
## Stop 18: the walk hands over
goals of issue 5
issue #7 asked for it
TEST(DaemonTest, Stop12Regression)
it is measured as in earlier stops
until this stop the lines printed 0
Tried at stop 11 and not kept.
a parallax temperature of 70 was tried
`GotoResult.final_steps` new in stop 10
stops 9-11 measured it
TEXT
cat >good.cc <<'TEXT'
// On a fault the engine calls Stop() to stop the body and the head.
sd_notify(0, "STOPPING=1");
// The walk stops 0.3 m from the target; stop 2 s later; stops 5 cm short.
// furniture that stops the robot; this stops the walk; a stop at the spot.
// Every request gets one reply (issues are tracked elsewhere).
TEXT
git add bad.md good.cc
out=$(bash "$check" "$dir" 2>&1) && { echo "check_history passed a tree with history:"; echo "$out"; exit 1; }
fail=0
for n in $(seq 1 12); do
  if ! grep -q "^bad.md:$n:" <<<"$out"; then echo "not flagged: bad.md line $n: $(sed -n "${n}p" bad.md)"; fail=1; fi
done
if grep "^good.cc:" <<<"$out"; then echo "flagged a legitimate line (above)"; fail=1; fi
[ $fail -eq 0 ] || exit 1
git rm -q --cached bad.md
rm bad.md
bash "$check" "$dir" >/dev/null || { echo "check_history failed a tree without history"; exit 1; }
echo "check_history_test: 12 kinds of history flagged, legitimate uses of 'stop' left alone"
