#!/usr/bin/env bash
# Set up a fresh Debian/Ubuntu machine: software GL for offscreen rendering, a virtual
# environment in .venv with sags_brax and its pinned dependencies. Safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .ci/apt-packages.txt ] && command -v apt-get >/dev/null 2>&1; then
  missing=$(for p in $(grep -v '^#' .ci/apt-packages.txt); do
              dpkg -s "$p" >/dev/null 2>&1 || echo "$p"; done)
  if [ -n "$missing" ]; then
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
  fi
fi
# a Python >= 3.11 (jax 0.9.2, flax, brax 0.14.2 and mujoco 4.0.1 need it) for the venv
PYTHON=""
for p in python3.13 python3.12 python3.11 python3; do
  if command -v "$p" >/dev/null 2>&1 &&
     "$p" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
    PYTHON=$p; break
  fi
done
if [ -z "$PYTHON" ]; then
  echo "setup: needs Python >= 3.11 (python3.13, python3.12, python3.11 or python3); none found" >&2
  exit 1
fi
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/pip install -q --disable-pip-version-check -e ".[dev]"
echo "setup done: .venv ready"
