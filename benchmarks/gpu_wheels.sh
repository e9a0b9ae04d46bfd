#!/usr/bin/env bash
# Wheels that a GPU machine without internet lacks (it has Python 3.12 and jax with CUDA),
# downloaded here into .gpu/ (git-ignored) for carrying there:
#
#   bash benchmarks/gpu_wheels.sh          # mujoco, mujoco-mjx, warp-lang (+ their small deps)
#
# Wheels under 20 MiB go to .gpu/small/; larger ones (warp-lang, ~150 MB, slimmed to 80 MB
# below) are split into 28 MiB parts, one folder each (.gpu/p1, .gpu/p2, ...), so that each fits
# one transfer.
# On the GPU machine: put every part into /tmp/parts/, then `bash .gpu/small/install.sh`
# joins them and installs everything into /tmp/site (export PYTHONPATH=/tmp/site).
# benchmarks/gpu_session.sh does that install itself when it finds .gpu/small.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
grep -qx '/.gpu/' .git/info/exclude 2>/dev/null || echo '/.gpu/' >> .git/info/exclude
rm -rf .gpu && mkdir -p .gpu/small .gpu/big
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 -d .gpu/big \
  "mujoco==4.1.0" "mujoco-core==4.1.0" "mujoco-studio==4.1.0" "mujoco-studio-wasm==4.1.0" "mujoco-mjx==4.1.0" \
  "warp-lang==1.20.1" "glfw" "pyopengl" "trimesh" "tqdm" "etils" "absl-py" "fsspec" "zipp" "optax" "chex" "websockets" "${@}"
# warp-lang (150 MB) travels slimmed: its CPU compiler (warp-clang.so, for CPU kernels only: the
# GPU compiles through NVRTC inside warp.so), examples and tests dropped and the rest xz-packed,
# 80 MB in three parts instead of six; install.sh unpacks it into /tmp/site as pip would.
for whl in .gpu/big/warp_lang-*.whl; do
  [ -f "$whl" ] || continue
  rm -rf .gpu/slim && mkdir -p .gpu/slim
  python3 -m zipfile -e "$whl" .gpu/slim
  rm -rf .gpu/slim/warp/bin/warp-clang.so .gpu/slim/warp/examples .gpu/slim/warp/tests
  tar cf - -C .gpu/slim . | xz -T0 -9 > ".gpu/big/$(basename "$whl" .whl).tar.xz"
  rm -rf .gpu/slim "$whl"
done
n=0
for whl in .gpu/big/*.whl .gpu/big/*.tar.xz; do
  [ -f "$whl" ] || continue
  if [ "$(stat -c %s "$whl")" -lt $((20 * 1024 * 1024)) ]; then mv "$whl" .gpu/small/; continue; fi
  name=$(basename "$whl")
  split -b 28M -d "$whl" ".gpu/big/$name.part"
  for part in .gpu/big/"$name".part*; do n=$((n + 1)); mkdir -p ".gpu/p$n"; mv "$part" ".gpu/p$n/"; done
  rm "$whl"
done
rmdir .gpu/big
cat > .gpu/small/install.sh <<'INSTALL'
#!/usr/bin/env bash
# join the carried parts (/tmp/parts) and install every wheel into /tmp/site
set -e
mkdir -p /tmp/parts /tmp/joined
for base in $(ls /tmp/parts | sed 's/\.part[0-9]*$//' | sort -u); do cat /tmp/parts/"$base".part* > /tmp/joined/"$base"; done
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site \
  "$(dirname "$0")"/*.whl $(ls /tmp/joined/*.whl 2>/dev/null)
for tarball in /tmp/joined/*.tar.xz; do
  [ -f "$tarball" ] || continue
  python3 -c "import sys, tarfile; tarfile.open(sys.argv[1]).extractall('/tmp/site', filter='data')" "$tarball"
done
INSTALL
du -sh .gpu/* | sed 's/^/  /'
