#!/usr/bin/env bash
# One GPU session's measurements, in one command (the device machine's warm window is short).
# Needs the wheels from ../shared/tools/gpu-wheels.sh installed first (.gpu/small/install.sh,
# after the warp parts; without them: pip install --target /tmp/site .gpu/small/*.whl, no warp).
# Usage on the GPU machine, from the repo root:  OUT=/some/dir bash benchmarks/gpu_session.sh
# Writes throughput_{jax,warp}.json, their logs, each sweep's log, summary and manifest to $OUT.
# SKIP_THROUGHPUT=1 runs only the sweeps.
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
: "${OUT:?set OUT}"
BATCHES=${BATCHES:-"1024 4096"}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import jax, mujoco, mujoco.mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" | tee -a "$OUT/gpu.txt"
if [ "${SKIP_THROUGHPUT:-0}" != 1 ]; then
timeout "${T_JAX:-230}" python3 benchmarks/episode_throughput.py --impl jax --batch $BATCHES --mujoco \
  --out "$OUT/throughput_jax.json" 2>&1 | grep -v Warning | tee "$OUT/jax.log"
if python3 -c "import warp" 2>/dev/null; then
  timeout "${T_WARP:-200}" python3 benchmarks/episode_throughput.py --impl warp --batch $BATCHES \
    --out "$OUT/throughput_warp.json" 2>&1 | grep -v Warning | tee "$OUT/warp.log"
else
  echo "warp-lang not installed: warp not timed" | tee "$OUT/warp.log"
fi
fi
# SWEEPS: which of sweeps/*.toml to run in full (default: the paper sweep), T_SWEEP s each
for name in ${SWEEPS:-paper}; do
  timeout "${T_SWEEP:-${T_PAPER:-120}}" python3 -m mjx_regrasp.cli sweep "sweeps/$name.toml" --out "/tmp/$name" \
    --no-progress 2>&1 | tee "$OUT/$name.log"
  cp "/tmp/$name/summary.csv" "$OUT/${name}_summary.csv" 2>/dev/null
  cp "/tmp/$name/manifest.json" "$OUT/${name}_manifest.json" 2>/dev/null
done
echo done
