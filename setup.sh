#!/usr/bin/env bash
# Sets up everything animesh needs on a fresh Debian machine: system packages (offscreen OpenGL,
# liblo-tools for the OSC peer tests, xvfb and xdotool for the window tests, Node.js for the glTF validator), a virtual environment in
# .venv with the exact versions of requirements.lock (with --test: requirements-test.lock, which adds
# the test tools) and the project installed editable on top, without letting pip re-resolve.
# The locks are written by tools/relock.sh (see docs/development.md). Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")"
want_test=0
[ "${1:-}" = "--test" ] && want_test=1

need_apt=()
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libglu1-mesa; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ "$want_test" = 1 ]; then
  for pkg in liblo-tools xvfb xdotool chromium nodejs npm; do
    if [ "$pkg" = nodejs ] || [ "$pkg" = npm ]; then command -v "${pkg/nodejs/node}" >/dev/null 2>&1 && continue; fi
    dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
  done
fi
if [ "${#need_apt[@]}" -gt 0 ]; then
  echo "setup: installing system packages: ${need_apt[*]}"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
lock=requirements.lock
if [ "$want_test" = 1 ]; then lock=requirements-test.lock; fi
.venv/bin/python -m pip install -q -r "$lock"
.venv/bin/python -m pip install -q --no-deps -e .
if [ "$want_test" = 1 ]; then
  if [ ! -x tools/node_modules/.bin/gltf_validator ] && [ ! -f tools/node_modules/gltf-validator/package.json ]; then
    echo "setup: installing the Khronos glTF validator (npm gltf-validator)"
    mkdir -p tools && (cd tools && npm install --silent --no-audit --no-fund gltf-validator >/dev/null 2>&1) || echo "setup: could not install gltf-validator; the validator tests will say so"
  fi
fi
# The audience page's three.js, vendored from the npm registry (pinned, integrity-checked).
if command -v npm >/dev/null 2>&1; then
  app/audience/fetch_three.sh || echo "setup: could not vendor three.js; the audience page will say so"
fi
echo "setup: ready (.venv)"
