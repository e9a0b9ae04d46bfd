#!/usr/bin/env bash
# Fresh-machine set-up: headless GL from Debian (for the scene picture), then the package
# with its dev and warp extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6"
  if ! dpkg -s $pkgs >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs >/dev/null
  fi
else
  echo "setup: not root or no apt-get; install EGL/OSMesa yourself for 'mjx-regrasp render'" >&2
fi
python3 -m pip install -q --disable-pip-version-check -e ".[dev,warp]"
