#!/usr/bin/env bash
# `cmake --install` of a build tree (ctest install_staging, label `package`; docs/deploy.md,
# "Build and install from source"): a staging prefix and DESTDIR keep every file under them,
# the staged unit names the staged paths, and a second install keeps an edited panolocd.conf.
#   bash deploy/test_install.sh BUILD_DIR
set -euo pipefail
build=$(cd "${1:?usage: test_install.sh BUILD_DIR}" && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/panoloc-install-XXXXXX")
trap 'rm -rf "$work"' EXIT
fail() {
  echo "FAIL: $*" >&2
  exit 1
}
sysconfdir=$(sed -n 's/^CMAKE_INSTALL_SYSCONFDIR:[A-Z]*=//p' "$build/CMakeCache.txt")
configured_prefix=$(sed -n 's/^CMAKE_INSTALL_PREFIX:[A-Z]*=//p' "$build/CMakeCache.txt")
case "$sysconfdir" in
  /*) staged_conf="$work/stage$sysconfdir/panoloc/panolocd.conf" ;;
  *) staged_conf="$work/stage/${sysconfdir:-etc}/panoloc/panolocd.conf" ;;
esac

echo "== cmake --install --prefix $work/stage (configured: $configured_prefix, sysconfdir ${sysconfdir:-etc})"
cmake --install "$build" --prefix "$work/stage" >"$work/log" 2>&1 || { cat "$work/log"; fail "install failed"; }
if grep -E '^-- (Installing|Up-to-date): ' "$work/log" | grep -v -- "-- [A-Za-z-]*: $work/stage/"; then
  fail "files installed outside the staging prefix (above)"
fi
[ -f "$staged_conf" ] || fail "no $staged_conf"
unit="$work/stage/lib/systemd/system/panolocd.service"
grep -q "^ExecStart=$work/stage/bin/panolocd .*--config $staged_conf" "$unit" ||
  fail "the staged unit does not name the staged paths: $(grep ^ExecStart "$unit")"
[ -x "$work/stage/bin/panolocd" ] || fail "no staged panolocd"
[ -f "$work/stage/share/panoloc/proto/api.proto" ] || fail "no staged api.proto"

echo "== again, with an edited configuration"
echo "# edited" >>"$staged_conf"
cmake --install "$build" --prefix "$work/stage" >"$work/log" 2>&1 || { cat "$work/log"; fail "install failed"; }
grep -q "^-- Keeping: $staged_conf" "$work/log" || fail "the second install does not say it keeps the file"
tail -n 1 "$staged_conf" | grep -q "# edited" || fail "the second install overwrote the edited configuration"

echo "== DESTDIR=$work/root cmake --install"
DESTDIR="$work/root" cmake --install "$build" >"$work/log" 2>&1 || { cat "$work/log"; fail "install failed"; }
if grep -E '^-- (Installing|Up-to-date): ' "$work/log" | grep -v -- "-- [A-Za-z-]*: $work/root/"; then
  fail "files installed outside DESTDIR (above)"
fi
echo "install_staging: ok"
