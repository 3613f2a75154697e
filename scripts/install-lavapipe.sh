#!/usr/bin/env bash
# Installs Mesa's lavapipe (software Vulkan) from Debian's bookworm-backports
# suite, upgrading an older one already installed. `bash scripts/setup.sh`
# runs it (with the window-test tools); it also runs on its own:
#   bash scripts/install-lavapipe.sh
#
# Why: Debian 12's own lavapipe (Mesa 22.3.6) re-compiles a shader at every
# draw whose shader branches on uniform-buffer values and never frees it
# (about 0.85 MB per draw per frame); Mesa 23.1 and later cache those
# variants. See docs/lavapipe.md.
#
# The suite is added to the Debian source the machine already has, reusing
# its mirror; no mirror host is written anywhere:
#   - deb822 /etc/apt/sources.list.d/debian.sources (Debian 12's own form):
#     the first `deb` stanza whose Suites line carries plain `bookworm` gains
#     `bookworm-backports`;
#   - classic /etc/apt/sources.list (a machine upgraded from Debian 11): the
#     first plain `bookworm` deb line (with `main`; cdrom lines skipped) lends
#     its options, URI and components to a bookworm-backports line in a new
#     /etc/apt/sources.list.d/bookworm-backports.list; sources.list itself is
#     left as it is.
# Nothing is added where bookworm-backports is already configured, and
# nothing at all is done where Mesa 23.1 or later is installed: idempotent.
#
# Needs root: run as root, or as a user with sudo (the script re-runs itself
# under sudo).
#
# For tests:
#   PHONG_APT_ROOT=DIR   use DIR/etc/apt/... instead of /etc/apt/...
#   PHONG_APT_DRY_RUN=1  run no apt-get and no dpkg: print what would run, and
#                        act as if no Mesa were installed (or, with
#                        PHONG_APT_DRY_RUN_MESA=VERSION, as if that version
#                        were). Needs no root. Source files are written only
#                        under a PHONG_APT_ROOT; without one the change is
#                        printed instead.
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive
fixed=23.1   # first Mesa release whose lavapipe caches inlined-uniform variants

self=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")
apt_root=${PHONG_APT_ROOT:-}
apt_root=${apt_root%/}
dry_run=
if [[ -n ${PHONG_APT_DRY_RUN:-} && ${PHONG_APT_DRY_RUN} != 0 ]]; then
  dry_run=1
fi

list_dir=$apt_root/etc/apt/sources.list.d
deb822=$list_dir/debian.sources
classic=$apt_root/etc/apt/sources.list
classic_new=$list_dir/bookworm-backports.list

say() { echo "lavapipe: $*"; }
die() { echo "error: $*" >&2; exit 1; }

# An apt-get action, or in a dry run the line it would run.
run() {
  if [[ -n $dry_run ]]; then echo "dry run: would run: $*"; else "$@"; fi
}
run_quiet() {
  if [[ -n $dry_run ]]; then echo "dry run: would run: $*"; else "$@" >/dev/null; fi
}

# The installed mesa-vulkan-drivers' version, empty when none is.
installed_mesa() {
  if [[ -n $dry_run ]]; then
    echo "${PHONG_APT_DRY_RUN_MESA:-}"
    return 0
  fi
  dpkg-query -W -f='${db:Status-Abbrev} ${Version}\n' mesa-vulkan-drivers 2>/dev/null \
    | awk '$1 == "ii" { print $2; exit }' || true
}
libvulkan_installed() {
  if [[ -n $dry_run ]]; then return 0; fi
  dpkg-query -W -f='${db:Status-Abbrev}\n' libvulkan1 2>/dev/null | grep -q '^ii'
}

current=$(installed_mesa)
if [[ -n $current ]] && dpkg --compare-versions "$current" ge "$fixed" \
   && libvulkan_installed; then
  say "mesa-vulkan-drivers $current already installed"
  exit 0
fi

# Root from here on (a dry run needs none).
if [[ -z $dry_run && $EUID -ne 0 ]]; then
  if [[ -n ${PHONG_APT_ELEVATED:-} ]]; then
    die "still not root after sudo"
  fi
  if ! command -v sudo >/dev/null 2>&1; then
    die "installing lavapipe needs root, and sudo is not installed: run it as root (su -c 'bash $self')"
  fi
  say "not root: running again under sudo"
  exec sudo -- env PHONG_APT_ELEVATED=1 PHONG_APT_ROOT="$apt_root" bash "$self" "$@"
fi

# A one-line-style `deb` entry up to its suite: `deb [options] URI `.
deb_entry='^[[:space:]]*deb[[:space:]]+(\[[^]]*\][[:space:]]+)?[^[:space:]]+[[:space:]]+'

# Whether some source (deb822 or one-line, any file) already has the suite.
backports_configured() {
  local f
  for f in "$list_dir"/*.sources; do
    [[ -f $f ]] || continue
    if awk 'tolower($0) ~ /^suites:/ && $0 ~ /[ \t:]bookworm-backports([ \t]|$)/ { found = 1 }
            END { exit !found }' "$f"; then
      return 0
    fi
  done
  for f in "$classic" "$list_dir"/*.list; do
    [[ -f $f ]] || continue
    if grep -qE "${deb_entry}bookworm-backports([[:space:]]|\$)" "$f"; then
      return 0
    fi
  done
  return 1
}

# Puts the content of file $2 at $1; in a dry run without PHONG_APT_ROOT,
# prints the change instead.
write_file() {
  local target=$1 content=$2
  if [[ -n $dry_run && -z $apt_root ]]; then
    echo "dry run: would write $target:"
    if [[ -f $target ]]; then diff -u "$target" "$content" || true; else cat "$content"; fi
  else
    mkdir -p "$(dirname "$target")"
    cat "$content" > "$target"
  fi
}

# deb822: prints the file with bookworm-backports appended to the Suites line
# of its first enabled `deb` stanza whose suites include plain `bookworm`.
# Fails if there is none.
extended_deb822() {
  [[ -f $deb822 ]] || return 1
  # Two passes over the file: find the line, then print with it extended.
  awk '
    function stanza_end() {
      if (!target && suites && is_deb && !disabled) target = suites
      suites = is_deb = disabled = 0
    }
    NR == FNR {
      if ($0 ~ /^[ \t]*$/) { stanza_end(); next }
      l = tolower($0)
      if (l ~ /^types:/ && l ~ /[ \t:]deb([ \t]|$)/) is_deb = 1
      if (l ~ /^enabled:/ && l ~ /[ \t:]no([ \t]|$)/) disabled = 1
      if (l ~ /^suites:/ && l ~ /[ \t:]bookworm([ \t]|$)/) suites = FNR
      next
    }
    !ended { stanza_end(); ended = 1 }
    FNR == target { sub(/[ \t]+$/, ""); $0 = $0 " bookworm-backports" }
    { print }
    END { if (!ended) stanza_end(); exit !target }
  ' "$deb822" "$deb822"
}

# Classic: prints a bookworm-backports line with the options, URI and
# components of the first plain `bookworm` deb line of sources.list that has
# `main` (a cdrom line is skipped). Fails if there is none.
classic_backports_line() {
  [[ -f $classic ]] || return 1
  awk '
    {
      l = $0
      sub(/^[ \t]+/, "", l)
      if (l !~ /^deb[ \t]/) next
      rest = substr(l, 4)
      sub(/[ \t]*#.*$/, "", rest)
      sub(/[ \t\r]+$/, "", rest)
      sub(/^[ \t]+/, "", rest)
      opts = ""
      if (rest ~ /^\[/) {
        i = index(rest, "]")
        if (!i) next
        opts = substr(rest, 1, i) " "
        rest = substr(rest, i + 1)
        sub(/^[ \t]+/, "", rest)
      }
      n = split(rest, f, /[ \t]+/)
      if (n < 3 || f[1] ~ /^cdrom:/ || f[2] != "bookworm") next
      comps = f[3]; has_main = (f[3] == "main")
      for (k = 4; k <= n; k++) { comps = comps " " f[k]; if (f[k] == "main") has_main = 1 }
      if (!has_main) next
      print "deb " opts f[1] " bookworm-backports " comps
      found = 1
      exit
    }
    END { exit !found }
  ' "$classic"
}

tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
if backports_configured; then
  say "bookworm-backports already configured"
elif [[ ! -f $deb822 && ! -f $classic ]]; then
  die "neither $deb822 (deb822) nor $classic (classic) exists: no Debian source to add bookworm-backports to (this script is for Debian 12, bookworm)"
elif extended_deb822 > "$tmp"; then
  write_file "$deb822" "$tmp"
  say "added bookworm-backports to the Suites of $deb822"
elif line=$(classic_backports_line); then
  {
    echo "# Added by scripts/install-lavapipe.sh (lavapipe from Mesa $fixed or later):"
    echo "# the mirror and components of the bookworm line of /etc/apt/sources.list."
    echo "$line"
  } > "$tmp"
  write_file "$classic_new" "$tmp"
  say "wrote $classic_new: $line"
else
  present=()
  if [[ -f $deb822 ]]; then present+=("$deb822"); fi
  if [[ -f $classic ]]; then present+=("$classic"); fi
  die "no bookworm source to extend with bookworm-backports in ${present[*]} (this script is for Debian 12, bookworm)"
fi

run apt-get update -qq
run_quiet apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1
if [[ -n $dry_run ]]; then
  say "dry run: nothing installed"
  exit 0
fi
now=$(installed_mesa)
if [[ -z $now ]] || ! dpkg --compare-versions "$now" ge "$fixed"; then
  die "mesa-vulkan-drivers ${now:-(none)} installed, older than $fixed: is bookworm-backports reachable? (apt-cache policy mesa-vulkan-drivers)"
fi
say "mesa-vulkan-drivers $now installed from bookworm-backports"
