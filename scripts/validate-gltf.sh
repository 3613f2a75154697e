#!/usr/bin/env bash
# Validates every .gltf/.glb under assets/ with the Khronos glTF validator
# (npm package `gltf-validator`, pinned below), installed on first use into
# the git-ignored .tools/gltf-validator/. Needs node and npm; the first run
# needs the npm registry. Prints each file's summary and every issue; exits
# non-zero if any file has an error (warnings, infos and hints are allowed).
set -euo pipefail
cd "$(dirname "$0")/.."

VERSION="2.0.0-dev.3.10"
PREFIX=".tools/gltf-validator"
PKG="$PREFIX/node_modules/gltf-validator/package.json"

installed=""
if [ -f "$PKG" ]; then
  installed="$(node -p "require('./$PKG').version")"
fi
if [ "$installed" != "$VERSION" ]; then
  mkdir -p "$PREFIX"
  npm install --prefix "$PREFIX" "gltf-validator@$VERSION" \
    --no-audit --no-fund --loglevel=error
fi

node scripts/validate-gltf.mjs "$PREFIX/node_modules/gltf-validator" assets
