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
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q --disable-pip-version-check -e ".[dev]"
echo "setup done: .venv ready"
