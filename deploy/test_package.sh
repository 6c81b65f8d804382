#!/usr/bin/env bash
# The Debian package, end to end (ctest package_deb, label `package`; docs/deploy.md):
#  1. scripts/package.sh packages the build tree;
#  2. its contents, control fields, conffiles and maintainer scripts are as deploy/ says;
#  3. extracted into a throwaway root, the installed panolocd runs there with the installed
#     configuration against the fake robot, answers the installed `panoloc status`, and stops
#     cleanly on SIGTERM;
#  4. dpkg installs it into another throwaway root (dpkg --root, maintainer scripts run
#     chrootless with DPKG_ROOT): the user `panoloc`, /var/lib/panoloc and the enabled unit are
#     there, nothing was started; an upgrade keeps an edited /etc/panoloc/panolocd.conf, also
#     when the new package's example changed (--force-confold, as apt's noninteractive
#     installs; the new one is left beside it as .dpkg-dist).
#   bash deploy/test_package.sh BUILD_DIR
set -euo pipefail
build=$(cd "${1:?usage: test_package.sh BUILD_DIR}" && pwd)
src=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/panoloc-package-XXXXXX")
daemon_pid=""
cleanup() {
  if [ -n "$daemon_pid" ]; then kill -KILL "$daemon_pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*" >&2
  exit 1
}
step() { echo "== $*"; }

step "package the build tree"
deb=$(bash "$src/scripts/package.sh" --build-dir "$build" --no-build --output "$work/out" | tail -n 1)
[ -f "$deb" ] || fail "scripts/package.sh made no package"
echo "$deb"

step "contents"
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' >"$work/contents"
expect=(/usr/bin/panolocd /usr/bin/panoloc /usr/lib/systemd/system/panolocd.service
        /etc/panoloc/panolocd.conf /usr/share/panoloc/panolocd.conf.example
        /usr/share/doc/panoloc/deploy.md /usr/share/doc/panoloc/daemon.md
        /usr/share/doc/panoloc/protocol.md /usr/share/panoloc/proto/api.proto)
if grep -q '^PANOLOC_MODULES:STRING=.*tools' "$build/CMakeCache.txt"; then
  expect+=(/usr/bin/panoloc-eval /usr/share/panoloc/plot_eval.py /usr/bin/panoloc-simbot)
fi
expect+=(/usr/lib/systemd/system/panoloc-bridge.service /usr/share/panoloc/bridge/webcam_bridge.py)
for proto in "$src"/proto/*.proto; do expect+=("/usr/share/panoloc/proto/$(basename "$proto")"); done
if [ -d "$src/python" ]; then expect+=(/usr/share/panoloc/python/); fi
for path in "${expect[@]}"; do
  grep -qx -- "$path" "$work/contents" || fail "the package lacks $path"
done
if grep -q '^/usr/local\|^/tmp\|^/home' "$work/contents"; then
  fail "the package has files outside the system prefix: $(grep '^/usr/local\|^/tmp\|^/home' "$work/contents" | head -3)"
fi

step "control fields, conffiles, maintainer scripts"
dpkg-deb -I "$deb" >"$work/info"
grep -q '^ Package: panoloc$' "$work/info" || fail "Package is not panoloc"
grep -q '^ Depends:.*adduser' "$work/info" || fail "Depends lacks adduser"
grep -q '^ Depends:.*libprotobuf' "$work/info" || fail "Depends lacks the libraries (shlibdeps)"
mkdir "$work/control"
dpkg-deb --ctrl-tarfile "$deb" | tar -x -C "$work/control"
[ "$(cat "$work/control/conffiles")" = /etc/panoloc/panolocd.conf ] ||
  fail "conffiles is not /etc/panoloc/panolocd.conf: $(cat "$work/control/conffiles")"
for script in postinst prerm postrm; do
  [ -x "$work/control/$script" ] || fail "$script is missing or not executable"
  sh -n "$work/control/$script" || fail "$script is not valid sh"
done
grep -q 'deb-systemd-helper enable panolocd.service' "$work/control/postinst" ||
  fail "postinst does not enable the unit"

step "extract into a throwaway root"
root="$work/root"
dpkg-deb -x "$deb" "$root"
unit="$root/usr/lib/systemd/system/panolocd.service"
for line in "Type=notify" "WatchdogSec=" \
    "ExecStart=/usr/bin/panolocd --data-dir /var/lib/panoloc --config /etc/panoloc/panolocd.conf" \
    "Documentation=file:///usr/share/doc/panoloc/deploy.md"; do
  grep -q "^$line" "$unit" || fail "the unit lacks '$line'"
done
# The bridge's unit names the packaged bridge, not a /usr/local one.
bridge_unit="$root/usr/lib/systemd/system/panoloc-bridge.service"
grep -q "/usr/share/panoloc/bridge/webcam_bridge.py" "$bridge_unit" ||
  fail "panoloc-bridge.service does not run /usr/share/panoloc/bridge/webcam_bridge.py"
if grep -q "/usr/local" "$bridge_unit"; then
  fail "panoloc-bridge.service names /usr/local: $(grep /usr/local "$bridge_unit" | head -2)"
fi
# Every page an installed page links to is installed.
for page in "$root"/usr/share/doc/panoloc/*.md; do
  for link in $(grep -o -E '(\]\(|docs/)[a-z_]+\.md' "$page" | sed -E 's/^(\]\(|docs\/)//' | sort -u); do
    [ -f "$root/usr/share/doc/panoloc/$link" ] ||
      fail "$(basename "$page") links to $link, which is not installed"
  done
done

step "run the installed panolocd from the throwaway root"
# The installed configuration, with the throwaway data directory, a free port and the small
# world (flags override the file).
mkfifo "$work/stdout"
"$root/usr/bin/panolocd" --config "$root/etc/panoloc/panolocd.conf" --data-dir "$work/data" \
  --listen 127.0.0.1:0 --robot sim:tiny >"$work/stdout" 2>"$work/stderr" &
daemon_pid=$!
exec 3<"$work/stdout"
line=""
read -r -t 120 line <&3 || fail "panolocd did not say 'listening on' within 120 s: $(cat "$work/stderr")"
exec 3<&-
case "$line" in
  "listening on "*) endpoint=${line#listening on } ;;
  *) fail "panolocd said '$line' instead of 'listening on ADDR:PORT'" ;;
esac
echo "panolocd: $line"
status=$("$root/usr/bin/panoloc" --connect "$endpoint" status) ||
  fail "the installed panoloc status failed: $status"
echo "$status" | head -n 3
echo "$status" | grep -qi 'idle' || fail "panoloc status does not say idle: $status"
kill -TERM "$daemon_pid"
rc=0
wait "$daemon_pid" || rc=$?
daemon_pid=""
[ $rc -eq 0 ] || fail "panolocd exited with $rc after SIGTERM: $(cat "$work/stderr")"

step "dpkg --root: install, then upgrade with an edited configuration"
droot="$work/dpkg-root"
mkdir -p "$droot/var/lib/dpkg/info" "$droot/var/lib/dpkg/updates" "$droot/etc"
touch "$droot/var/lib/dpkg/status" "$droot/var/lib/dpkg/available"
printf 'root:x:0:0:root:/root:/bin/sh\n' >"$droot/etc/passwd"
printf 'root:x:0:\n' >"$droot/etc/group"
printf 'root:*:19000:0:99999:7:::\n' >"$droot/etc/shadow"
printf 'root:*::\n' >"$droot/etc/gshadow"
dpkg_root=(dpkg --root="$droot" --force-script-chrootless --force-depends --force-confold
           --force-confdef)
if [ "$(id -u)" -ne 0 ]; then dpkg_root+=(--force-not-root); fi
"${dpkg_root[@]}" -i "$deb" >"$work/dpkg.log" 2>&1 || { cat "$work/dpkg.log"; fail "dpkg -i failed"; }
grep -q '^panoloc:' "$droot/etc/passwd" || fail "postinst did not create the user panoloc"
[ -d "$droot/var/lib/panoloc" ] || fail "postinst did not create /var/lib/panoloc"
[ "$(stat -c %a "$droot/var/lib/panoloc")" = 700 ] || fail "/var/lib/panoloc is not mode 0700"
[ -L "$droot/etc/systemd/system/multi-user.target.wants/panolocd.service" ] ||
  fail "postinst did not enable panolocd.service"
grep -q '^Status: install ok installed' "$droot/var/lib/dpkg/status" || fail "not installed"

# The administrator edits the configuration.
sed -i 's|^robot: "sim:living_room"|robot: "sim:office"  # edited|' "$droot/etc/panoloc/panolocd.conf"
grep -q 'edited' "$droot/etc/panoloc/panolocd.conf" || fail "could not edit the configuration"

# Version 2 of the package: the same files, then also a changed example configuration.
repack() {  # repack VERSION CHANGE_CONF OUT
  local dir="$work/repack-$1"
  dpkg-deb -R "$deb" "$dir"
  sed -i "s/^Version: .*/Version: $1/" "$dir/DEBIAN/control"
  if [ "$2" = 1 ]; then echo "# a new option's documentation" >>"$dir/etc/panoloc/panolocd.conf"; fi
  dpkg-deb --root-owner-group -b "$dir" "$3" >/dev/null
}
version=$(dpkg-deb -f "$deb" Version)
repack "$version+upgrade1" 0 "$work/upgrade1.deb"
"${dpkg_root[@]}" -i "$work/upgrade1.deb" >"$work/dpkg.log" 2>&1 || { cat "$work/dpkg.log"; fail "upgrade failed"; }
grep -q 'edited' "$droot/etc/panoloc/panolocd.conf" || fail "the upgrade overwrote the edited configuration"
repack "$version+upgrade2" 1 "$work/upgrade2.deb"
"${dpkg_root[@]}" -i "$work/upgrade2.deb" >"$work/dpkg.log" 2>&1 || { cat "$work/dpkg.log"; fail "upgrade failed"; }
grep -q 'edited' "$droot/etc/panoloc/panolocd.conf" ||
  fail "the upgrade with a new example overwrote the edited configuration"
grep -q "a new option" "$droot/etc/panoloc/panolocd.conf.dpkg-dist" ||
  fail "the new example is not beside it as panolocd.conf.dpkg-dist"
grep -q "^Version: $version+upgrade2" "$droot/var/lib/dpkg/status" || fail "not upgraded"
[ -L "$droot/etc/systemd/system/multi-user.target.wants/panolocd.service" ] ||
  fail "the upgrade disabled panolocd.service"
echo "package_deb: ok ($(basename "$deb"))"
