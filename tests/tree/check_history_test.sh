#!/usr/bin/env bash
# Checks check_history.sh itself: it flags each kind of development history and leaves the
# product's own words alone (the body's stop, systemd's STOPPING=1, Stop(), a distance short).
# The samples are written with @S@ / @I@ / @T@ for the words, so that this file itself reads as
# product text; sed puts the words in.
# Usage: check_history_test.sh SOURCE_DIR
set -euo pipefail
check="$(cd "$1" && pwd)/tests/tree/check_history.sh"
[ -f "$check" ] || { echo "check_history_test: $check not found" >&2; exit 1; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cd "$dir"
git init -q .
cat >bad.md <<'TEXT'
The heading is fitted since @S@ 16.
Kept for @S@ 12's commands.
## @Sc@ 18: the walk hands over
goals of @I@ 5
@I@ #7 asked for it
TEST(DaemonTest, @Sc@12Regression)
it is measured as in earlier @S@s
until this @S@ the lines printed 0
@Tc@ at @S@ 11 and not kept.
a parallax temperature of 70 was @T@
`GotoResult.final_steps` new in @S@ 10
@S@s 9-11 measured it
TEXT
cat >good.cc <<'TEXT'
// On a fault the engine calls @Sc@() to @S@ the body and the head.
sd_notify(0, "STOPPING=1");
// The walk @S@s 0.3 m from the target; @S@ 2 s later; @S@s 5 cm short.
// furniture that @S@s the robot; this @S@s the walk; a @S@ at the spot.
// Every request gets one reply (@I@s are tracked elsewhere).
TEXT
sed -i 's/@Sc@/Stop/g; s/@S@/stop/g; s/@I@/issue/g; s/@Tc@/Tried/g; s/@T@/tried/g' bad.md good.cc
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
