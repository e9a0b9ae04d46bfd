#!/usr/bin/env bash
# One GPU session's measurements, in one command (the device machine's warm window is short).
# Needs mujoco and mujoco-mjx (and warp-lang for impl=warp) on the GPU machine: if they are
# missing, the wheels that benchmarks/gpu_wheels.sh put in .gpu/ are installed first.
# Usage on the GPU machine, from the repo root:  OUT=/some/dir bash benchmarks/gpu_session.sh
# Writes the bench results (<device>-<date>.json), its log, each sweep's log, summary and manifest to $OUT.
# SKIP_THROUGHPUT=1 runs only the sweeps.
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
: "${OUT:?set OUT}"
BATCHES=${BATCHES:-"1024 4096"}
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  [ -f .gpu/small/install.sh ] || { echo "no mujoco here and no .gpu/ wheels: run benchmarks/gpu_wheels.sh" >&2; exit 2; }
  bash .gpu/small/install.sh
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import jax, mujoco, mujoco.mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" | tee -a "$OUT/gpu.txt"
if [ "${SKIP_THROUGHPUT:-0}" != 1 ]; then
impls="jax"; python3 -c "import warp" 2>/dev/null && impls="jax warp"
timeout "${T_BENCH:-400}" python3 benchmarks/bench.py --mode closed_loop logged controller ceiling --impl $impls \
  --batch $BATCHES --out "$OUT" 2>&1 | grep -v Warning | tee "$OUT/bench.log"
fi
# SWEEPS: which of sweeps/*.toml to run in full (default: the paper sweep), T_SWEEP s each
for name in ${SWEEPS:-paper}; do
  timeout "${T_SWEEP:-${T_PAPER:-120}}" python3 -m mjx_regrasp.cli sweep "sweeps/$name.toml" --out "/tmp/$name" \
    --no-progress 2>&1 | tee "$OUT/$name.log"
  cp "/tmp/$name/summary.csv" "$OUT/${name}_summary.csv" 2>/dev/null
  cp "/tmp/$name/manifest.json" "$OUT/${name}_manifest.json" 2>/dev/null
done
echo done
