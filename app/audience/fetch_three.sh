#!/usr/bin/env bash
# Vendors three.js for the audience page from the npm registry: one pinned version, its tarball
# checked against the registry's sha512 integrity, and only the files the page loads unpacked
# into app/audience/static/vendor/ (git ignores it; the package ships it), with the licence
# beside them. Idempotent: nothing is fetched when the pinned version is already there.
set -euo pipefail
THREE_VERSION=0.170.0
THREE_INTEGRITY='sha512-FQK+LEpYc0fBD+J8g6oSEyyNzjp+Q7Ks1C568WWaoMRLW+TkNNWmenWeGgJjV105Gd+p/2ql1ZcjYvNiPZBhuQ=='
FILES=(build/three.module.min.js examples/jsm/loaders/GLTFLoader.js examples/jsm/utils/BufferGeometryUtils.js
       examples/jsm/controls/OrbitControls.js LICENSE)
cd "$(dirname "$0")"
dest=static/vendor
if [ -f "$dest/VERSION" ] && [ "$(cat "$dest/VERSION")" = "three@$THREE_VERSION" ]; then
  exit 0
fi
command -v npm >/dev/null 2>&1 || { echo "audience: npm not found, cannot vendor three.js (the audience page will say so)"; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent "three@$THREE_VERSION" >/dev/null)
tgz="$work/three-$THREE_VERSION.tgz"
got="sha512-$(python3 -c 'import base64, hashlib, sys; print(base64.b64encode(hashlib.sha512(open(sys.argv[1], "rb").read()).digest()).decode())' "$tgz")"
if [ "$got" != "$THREE_INTEGRITY" ]; then
  echo "audience: three@$THREE_VERSION tarball integrity $got does not match the pinned $THREE_INTEGRITY" >&2
  exit 1
fi
tar -xzf "$tgz" -C "$work" "${FILES[@]/#/package/}"
rm -rf "$dest.new" && mkdir -p "$dest.new"
for f in "${FILES[@]}"; do
  mkdir -p "$dest.new/$(dirname "$f")"
  cp "$work/package/$f" "$dest.new/$f"
done
echo "three@$THREE_VERSION" > "$dest.new/VERSION"
echo "three.js $THREE_VERSION (https://www.npmjs.com/package/three), MIT licence: see LICENSE in this folder" > "$dest.new/NOTICE"
rm -rf "$dest" && mv "$dest.new" "$dest"
echo "audience: vendored three@$THREE_VERSION into app/audience/$dest"
