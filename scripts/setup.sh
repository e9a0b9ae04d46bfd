#!/usr/bin/env bash
# Fresh-machine set-up: headless GL from Debian (for the scene picture), then a virtual
# environment .venv/ with Python >= 3.12 and the package with its dev, warp, video and notebook extras in it
# (editable). Safe to run again. PYTHON=/path/to/python3.12 picks the interpreter.
#
# Why 3.12: the newest JAX for Python 3.11 is 0.10.2, whose CPU LAPACK kernels deadlock
# batched Cholesky factorisations (MJX's Newton solver) on a small thread pool: the paper's
# fig5 (64 episodes) hung at 0 % CPU on the 2-core machine; jaxlib 0.11.2 and later run the
# batch inline.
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
find_python() {
  for p in "${PYTHON:-}" python3.13 python3.12 python3 "$HOME"/.pyenv/versions/3.1[2-9]*/bin/python3; do
    [ -n "$p" ] && command -v "$p" >/dev/null 2>&1 || continue
    if "$p" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then command -v "$p"; return; fi
  done
  return 1
}
py=$(find_python) || { echo "setup: needs Python >= 3.12 (set PYTHON=...)" >&2; exit 1; }
[ -x .venv/bin/python ] || "$py" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".[dev,warp,video,notebook]"
echo "setup: installed into .venv ($(.venv/bin/python --version)); activate it with: . .venv/bin/activate"
