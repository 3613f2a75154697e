#!/usr/bin/env bash
# Set-up of a Debian 12 machine for this repository's tests, in one line:
#   bash scripts/setup.sh
# It installs
#   - Mesa's lavapipe (software Vulkan), Mesa 23.1 or later from
#     bookworm-backports, through scripts/install-lavapipe.sh (see there why);
#   - the demo's window-test tools: xvfb (an X server of the tests' own),
#     xdotool (drives it) and x11-apps.
# Runs as root, or as a user with sudo (used only for what is missing).
# Idempotent: what is installed already is left alone, and a machine with
# everything runs no apt-get at all.
#
# For tests, as for install-lavapipe.sh (passed through to it):
#   PHONG_APT_ROOT=DIR   use DIR/etc/apt/... instead of /etc/apt/...
#   PHONG_APT_DRY_RUN=1  run no apt-get and no dpkg, print what would run, and
#                        take nothing as installed.
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
dry_run=
if [[ -n ${PHONG_APT_DRY_RUN:-} && ${PHONG_APT_DRY_RUN} != 0 ]]; then
  dry_run=1
fi
window_tools=(xvfb xdotool x11-apps)

say() { echo "setup: $*"; }
die() { echo "error: $*" >&2; exit 1; }

# 1. lavapipe (the script asks for root itself, and only when it has work).
bash "$here/install-lavapipe.sh"

# 2. The window-test tools not installed yet.
installed() {
  if [[ -n $dry_run ]]; then return 1; fi
  dpkg-query -W -f='${db:Status-Abbrev}\n' "$1" 2>/dev/null | grep -q '^ii'
}
missing=()
for p in "${window_tools[@]}"; do
  if ! installed "$p"; then missing+=("$p"); fi
done
if (( ${#missing[@]} == 0 )); then
  say "window-test tools already installed (${window_tools[*]})"
  exit 0
fi

# Runs "$@" as root: directly, or through sudo; in a dry run, prints it.
as_root() {
  if [[ -n $dry_run ]]; then
    echo "dry run: would run: $*"
  elif (( EUID == 0 )); then
    "$@"
  elif command -v sudo >/dev/null 2>&1; then
    sudo -- env DEBIAN_FRONTEND=noninteractive "$@"
  else
    die "installing ${missing[*]} needs root, and sudo is not installed: run it as root (su -c 'bash $here/setup.sh')"
  fi
}
if [[ -z $dry_run && $EUID -ne 0 ]]; then
  say "not root: installing ${missing[*]} through sudo"
fi
as_root apt-get update -qq
as_root apt-get install -y -qq "${missing[@]}"
if [[ -n $dry_run ]]; then
  say "dry run: nothing installed"
else
  say "installed ${missing[*]}"
fi
