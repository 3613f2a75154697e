#!/usr/bin/env bash
# Installs Mesa's lavapipe (software Vulkan) from Debian's bookworm-backports
# suite, upgrading an older one already installed.
#
# Why: Debian 12's own lavapipe (Mesa 22.3.6) re-compiles a shader at every
# draw whose shader branches on uniform-buffer values and never frees it
# (about 0.85 MB per draw per frame); Mesa 23.1 and later cache those
# variants. See README, "The software driver".
#
# The suite is added to the Debian source the machine already has (the deb822
# `debian.sources` file), by editing its `Suites:` line; no mirror host is
# written anywhere. Needs root. Idempotent.
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive
sources=/etc/apt/sources.list.d/debian.sources
fixed=23.1   # first Mesa release whose lavapipe caches inlined-uniform variants

installed_mesa() { dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true; }

current=$(installed_mesa)
if [[ -n "$current" ]] && dpkg --compare-versions "$current" ge "$fixed" \
   && dpkg -s libvulkan1 >/dev/null 2>&1; then
  echo "lavapipe: mesa-vulkan-drivers $current already installed"
  exit 0
fi

if [[ ! -f "$sources" ]]; then
  echo "error: $sources not found: cannot add bookworm-backports to the configured Debian source" >&2
  exit 1
fi
# The stanza whose Suites line carries plain `bookworm` (not -security) gains
# bookworm-backports, once.
if ! grep -qE '^Suites:.*\bbookworm-backports\b' "$sources"; then
  tmp=$(mktemp)
  awk '/^Suites:/ && $0 ~ /(^|[ \t])bookworm([ \t]|$)/ && $0 !~ /bookworm-backports/ { $0 = $0 " bookworm-backports" } { print }' \
    "$sources" > "$tmp"
  cat "$tmp" > "$sources"
  rm -f "$tmp"
fi
grep -qE '^Suites:.*\bbookworm-backports\b' "$sources" || {
  echo "error: $sources has no Suites line with bookworm to extend" >&2; exit 1; }

apt-get update -qq
apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
echo "lavapipe: mesa-vulkan-drivers $(installed_mesa) installed from bookworm-backports"
