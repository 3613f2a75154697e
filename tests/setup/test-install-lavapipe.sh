#!/usr/bin/env bash
# Tests scripts/install-lavapipe.sh (and scripts/setup.sh, which runs it) on
# fake apt source files in temporary directories: PHONG_APT_ROOT points the
# scripts there, PHONG_APT_DRY_RUN=1 has them run no apt-get and no dpkg (and
# take no Mesa as installed). Nothing of the machine's own /etc/apt is read or
# written, and no root is needed.
#
#   bash tests/setup/test-install-lavapipe.sh     (from the repository root)
#
# Prints one line a check and `N passed, M failed` at the end; exits nonzero
# when a check failed.
set -uo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
script=$repo/scripts/install-lavapipe.sh
setup=$repo/scripts/setup.sh
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

passed=0
failed=0
pass() { passed=$((passed + 1)); echo "ok   $*"; }
fail() { failed=$((failed + 1)); echo "FAIL $*"; }
# check NAME COMMAND...: a check passes when COMMAND succeeds.
check() {
  local name=$1
  shift
  if "$@"; then pass "$name"; else fail "$name"; fi
}

# A fresh fake root: DIR/etc/apt/sources.list.d.
new_root() {
  local d=$work/$1
  mkdir -p "$d/etc/apt/sources.list.d"
  echo "$d"
}
# Runs the script ($2, default install-lavapipe.sh) in a dry run on root $1:
# output in $1/out, exit status in $1/rc.
dry_run() {
  local root=$1 what=${2:-$script}
  PHONG_APT_ROOT=$root PHONG_APT_DRY_RUN=1 bash "$what" >"$root/out" 2>&1
  echo $? >"$root/rc"
}
rc_is() { [[ $(cat "$1/rc") == "$2" ]]; }
rc_nonzero() { [[ $(cat "$1/rc") != 0 ]]; }
out_has() { grep -qF -- "$2" "$1/out"; }
out_lacks() { ! grep -qF -- "$2" "$1/out"; }
# A copy of the root's etc/ (to compare a later run's against).
snapshot() { rm -rf "$1/etc.before"; cp -a "$1/etc" "$1/etc.before"; }
unchanged() { diff -r "$1/etc.before" "$1/etc" >/dev/null; }
# Whether a second run leaves the files as the first left them.
idempotent() {
  local root=$1
  snapshot "$root"
  dry_run "$root" "${2:-$script}"
  rc_is "$root" 0 && unchanged "$root" && out_has "$root" "bookworm-backports already configured"
}
installs_from_backports() {
  out_has "$1" "would run: apt-get update -qq" &&
    out_has "$1" "would run: apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1"
}
runs_no_apt() { out_lacks "$1" "apt-get"; }

debian_sources='Types: deb
# http://snapshot.example.invalid/archive/debian/20250520T000000Z
URIs: http://example.invalid/debian
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://example.invalid/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg'

# (a) deb822: the bookworm stanza gains bookworm-backports, nothing else
# changes.
r=$(new_root deb822)
f=$r/etc/apt/sources.list.d/debian.sources
echo "$debian_sources" >"$f"
expected=$r/expected
echo "$debian_sources" | sed 's/^Suites: bookworm bookworm-updates$/& bookworm-backports/' >"$expected"
dry_run "$r"
check "deb822: exits 0" rc_is "$r" 0
check "deb822: Suites line extended" grep -qx 'Suites: bookworm bookworm-updates bookworm-backports' "$f"
check "deb822: security stanza untouched" grep -qx 'Suites: bookworm-security' "$f"
check "deb822: nothing else changed" cmp -s "$expected" "$f"
check "deb822: no .list written" test ! -e "$r/etc/apt/sources.list.d/bookworm-backports.list"
check "deb822: no sources.list written" test ! -e "$r/etc/apt/sources.list"
check "deb822: installs from bookworm-backports" installs_from_backports "$r"
check "deb822: second run changes nothing" idempotent "$r"

# (a2) deb822: the first enabled `deb` stanza with plain bookworm, not a
# deb-src one or a disabled one; field names in any case.
r=$(new_root deb822-stanzas)
f=$r/etc/apt/sources.list.d/debian.sources
cat >"$f" <<'EOF'
Types: deb-src
URIs: http://example.invalid/debian
Suites: bookworm
Components: main

Enabled: no
Types: deb
URIs: http://example.invalid/old
Suites: bookworm
Components: main

types: deb deb-src
uris: http://example.invalid/debian
suites: bookworm bookworm-updates
components: main contrib
EOF
dry_run "$r"
check "deb822 stanzas: exits 0" rc_is "$r" 0
check "deb822 stanzas: the enabled deb stanza extended" grep -qx 'suites: bookworm bookworm-updates bookworm-backports' "$f"
check "deb822 stanzas: only it" test "$(grep -c bookworm-backports "$f")" = 1

# (b) classic sources.list: a new bookworm-backports.list with the URI and
# components of the bookworm line; sources.list itself untouched.
r=$(new_root classic)
f=$r/etc/apt/sources.list
new=$r/etc/apt/sources.list.d/bookworm-backports.list
cat >"$f" <<'EOF'
# deb cdrom:[Debian GNU/Linux 11.0.0 _Bullseye_ - Official amd64 NETINST 20210814-10:07]/ bullseye main

deb http://example.invalid/debian bookworm main contrib
deb-src http://example.invalid/debian bookworm main contrib

deb http://example.invalid/debian-security bookworm-security main contrib
deb http://example.invalid/debian bookworm-updates main contrib
EOF
cp "$f" "$r/sources.list.orig"
dry_run "$r"
check "classic: exits 0" rc_is "$r" 0
check "classic: backports line written" grep -qx 'deb http://example.invalid/debian bookworm-backports main contrib' "$new"
check "classic: one deb line in it" test "$(grep -c '^deb' "$new")" = 1
check "classic: sources.list untouched" cmp -s "$r/sources.list.orig" "$f"
check "classic: no debian.sources written" test ! -e "$r/etc/apt/sources.list.d/debian.sources"
check "classic: installs from bookworm-backports" installs_from_backports "$r"
check "classic: second run changes nothing" idempotent "$r"

# (b2) classic: a cdrom line and a third-party bookworm line (no `main`) are
# skipped; options and a trailing slash are kept.
r=$(new_root classic-options)
f=$r/etc/apt/sources.list
new=$r/etc/apt/sources.list.d/bookworm-backports.list
cat >"$f" <<'EOF'
deb cdrom:[Debian GNU/Linux 12.0.0 _Bookworm_ - Official amd64 DVD Binary-1]/ bookworm main
deb [arch=amd64 signed-by=/etc/apt/keyrings/other.asc] https://example.invalid/other bookworm stable
  deb [arch=amd64] http://example.invalid/debian/ bookworm main non-free-firmware   # the mirror
EOF
dry_run "$r"
check "classic options: exits 0" rc_is "$r" 0
check "classic options: Debian line's options, URI, components" \
  grep -qx 'deb \[arch=amd64\] http://example.invalid/debian/ bookworm-backports main non-free-firmware' "$new"
check "classic options: second run changes nothing" idempotent "$r"

# (c) already carrying backports: nothing changes, first run included.
r=$(new_root deb822-has-backports)
echo "$debian_sources" | sed 's/^Suites: bookworm bookworm-updates$/& bookworm-backports/' \
  >"$r/etc/apt/sources.list.d/debian.sources"
check "deb822 with backports: first run changes nothing" idempotent "$r"
check "deb822 with backports: still installs from bookworm-backports" installs_from_backports "$r"
check "deb822 with backports: second run changes nothing" idempotent "$r"

r=$(new_root classic-has-backports-list)
echo 'deb http://example.invalid/debian bookworm main' >"$r/etc/apt/sources.list"
echo 'deb http://example.invalid/debian bookworm-backports main' \
  >"$r/etc/apt/sources.list.d/bookworm-backports.list"
check "classic with a backports .list: first run changes nothing" idempotent "$r"
check "classic with a backports .list: second run changes nothing" idempotent "$r"

r=$(new_root classic-has-backports-line)
printf '%s\n' 'deb http://example.invalid/debian bookworm main' \
  'deb http://example.invalid/debian bookworm-backports main' >"$r/etc/apt/sources.list"
check "classic with a backports line: first run changes nothing" idempotent "$r"
check "classic with a backports line: no .list written" \
  test ! -e "$r/etc/apt/sources.list.d/bookworm-backports.list"

# (d) neither file: a clear error, nonzero exit, nothing run.
r=$(new_root neither)
dry_run "$r"
check "neither: nonzero exit" rc_nonzero "$r"
check "neither: says so" out_has "$r" "error: neither $r/etc/apt/sources.list.d/debian.sources (deb822) nor $r/etc/apt/sources.list (classic) exists"
check "neither: runs no apt-get" runs_no_apt "$r"
check "neither: writes nothing" test -z "$(find "$r/etc" -type f)"

# (e) sources without bookworm (not Debian 12): a clear error.
r=$(new_root no-bookworm)
echo "$debian_sources" | sed 's/bookworm/trixie/g' >"$r/etc/apt/sources.list.d/debian.sources"
echo 'deb http://example.invalid/debian trixie main' >"$r/etc/apt/sources.list"
snapshot "$r"
dry_run "$r"
check "no bookworm: nonzero exit" rc_nonzero "$r"
check "no bookworm: says so" out_has "$r" "error: no bookworm source to extend with bookworm-backports"
check "no bookworm: runs no apt-get" runs_no_apt "$r"
check "no bookworm: changes nothing" unchanged "$r"

# (f) the early exit: Mesa 23.1 or later installed (as a dry run is told).
if command -v dpkg >/dev/null 2>&1; then
  r=$(new_root mesa-new)
  echo "$debian_sources" >"$r/etc/apt/sources.list.d/debian.sources"
  snapshot "$r"
  PHONG_APT_DRY_RUN_MESA=25.0.7-2~bpo12+1 dry_run "$r"
  check "Mesa 25 installed: exits 0" rc_is "$r" 0
  check "Mesa 25 installed: says so" out_has "$r" "lavapipe: mesa-vulkan-drivers 25.0.7-2~bpo12+1 already installed"
  check "Mesa 25 installed: changes nothing" unchanged "$r"
  check "Mesa 25 installed: runs no apt-get" runs_no_apt "$r"

  r=$(new_root mesa-old)
  f=$r/etc/apt/sources.list.d/debian.sources
  echo "$debian_sources" >"$f"
  PHONG_APT_DRY_RUN_MESA=22.3.6-1+deb12u1 dry_run "$r"
  check "Mesa 22.3.6 installed: upgrades from bookworm-backports" installs_from_backports "$r"
  check "Mesa 22.3.6 installed: Suites line extended" grep -qx 'Suites: bookworm bookworm-updates bookworm-backports' "$f"
else
  echo "skip Mesa version checks (no dpkg to compare versions)"
fi

# (g) no mirror host written into the script.
check "script names no mirror host" bash -c '! grep -nE "https?://|deb\.debian\.org|ftp\.[a-z.]*debian\.org" "$1"' _ "$script"

# (h) setup.sh passes the variables through and adds the window-test tools.
r=$(new_root setup)
f=$r/etc/apt/sources.list.d/debian.sources
echo "$debian_sources" >"$f"
dry_run "$r" "$setup"
check "setup: exits 0" rc_is "$r" 0
check "setup: lavapipe's source edited under PHONG_APT_ROOT" grep -qx 'Suites: bookworm bookworm-updates bookworm-backports' "$f"
check "setup: installs lavapipe from bookworm-backports" installs_from_backports "$r"
check "setup: installs the window-test tools" out_has "$r" "would run: apt-get install -y -qq xvfb xdotool x11-apps"
check "setup: second run changes nothing" idempotent "$r" "$setup"

# (i) not root: install-lavapipe.sh runs itself again under sudo, or says it
# cannot. Not a dry run, so with stand-ins: a dpkg-query that knows no
# package and a sudo that only records how it was called. Runs as the
# current user when not root, else (when root) as nobody through setpriv.
user_run=()
if (( EUID != 0 )); then
  user_run=(env)
elif command -v setpriv >/dev/null 2>&1 && setpriv --reuid=65534 --regid=65534 --clear-groups true 2>/dev/null; then
  user_run=(setpriv --reuid=65534 --regid=65534 --clear-groups env)
fi
if (( ${#user_run[@]} )); then
  u=$work/user
  mkdir -p "$u/scripts" "$u/bin" "$u/nosudo"
  cp "$script" "$u/scripts/"
  printf '#!/bin/sh\nexit 1\n' >"$u/bin/dpkg-query"
  printf '#!/bin/sh\necho "sudo $*" >"%s/sudo.log"\n' "$u" >"$u/bin/sudo"
  chmod 755 "$u/bin/dpkg-query" "$u/bin/sudo"
  # A PATH without sudo: the few tools the script needs before its check.
  cp "$u/bin/dpkg-query" "$u/nosudo/"
  for t in bash env dirname basename awk; do ln -s "$(command -v "$t")" "$u/nosudo/$t"; done
  r=$(new_root user-sudo)
  echo "$debian_sources" >"$r/etc/apt/sources.list.d/debian.sources"
  snapshot "$r"
  chmod -R a+rwX "$work"
  "${user_run[@]}" PATH="$u/bin:$PATH" PHONG_APT_ROOT="$r" bash "$u/scripts/install-lavapipe.sh" >"$r/out" 2>&1
  echo $? >"$r/rc"
  check "user with sudo: exits 0" rc_is "$r" 0
  check "user with sudo: says so" out_has "$r" "lavapipe: not root: running again under sudo"
  check "user with sudo: runs itself under sudo" \
    grep -qxF "sudo -- env PHONG_APT_ELEVATED=1 PHONG_APT_ROOT=$r bash $u/scripts/install-lavapipe.sh" "$u/sudo.log"
  check "user with sudo: changes nothing itself" unchanged "$r"

  r=$(new_root user-no-sudo)
  echo "$debian_sources" >"$r/etc/apt/sources.list.d/debian.sources"
  snapshot "$r"
  chmod -R a+rwX "$work"
  "${user_run[@]}" PATH="$u/nosudo" PHONG_APT_ROOT="$r" bash "$u/scripts/install-lavapipe.sh" >"$r/out" 2>&1
  echo $? >"$r/rc"
  check "user without sudo: nonzero exit" rc_nonzero "$r"
  check "user without sudo: says so" out_has "$r" "error: installing lavapipe needs root, and sudo is not installed"
  check "user without sudo: changes nothing" unchanged "$r"
else
  echo "skip not-root checks (root without setpriv)"
fi

echo "$passed passed, $failed failed"
(( failed == 0 ))
