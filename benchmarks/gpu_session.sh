#!/usr/bin/env bash
# One GPU session's measurements, in one command (the device machine's warm window is short).
# Needs mujoco and mujoco-mjx (and warp-lang for impl=warp) on the GPU machine: if they are
# missing, the wheels that benchmarks/gpu_wheels.sh put in .gpu/ are installed first.
# Usage on the GPU machine, from the repo root:  OUT=/some/dir bash benchmarks/gpu_session.sh
#   BATCHES="16384 65536"  bench batches;  BENCH_ARGS="--set gait.max_visits=1"  more bench args
#   SKIP_THROUGHPUT=1      only the sweeps
#   SWEEPS="paper tracking" which of sweeps/*.toml to run, T_SWEEP s each, SWEEP_ARGS more --set args
# Everything (bench json and log, each sweep's log, summary.csv, episodes table, manifest) is
# packed into $OUT/results.tgz (a call brings back at most 8 files); logs are also copied.
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
: "${OUT:?set OUT}"
WORK=/tmp/gpu_out; mkdir -p "$WORK"
BATCHES=${BATCHES:-"1024 4096"}
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  [ -f .gpu/small/install.sh ] || { echo "no mujoco here and no .gpu/ wheels: run benchmarks/gpu_wheels.sh" >&2; exit 2; }
  bash .gpu/small/install.sh
fi
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, mujoco.mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
  git log -1 --format='commit %H %s' 2>/dev/null; } | tee "$WORK/gpu.txt"
pack() { tar czf "$OUT/results.tgz" -C "$WORK" . ; cp "$WORK"/*.log "$WORK/gpu.txt" "$OUT/" 2>/dev/null; }
trap pack EXIT
if [ "${SKIP_THROUGHPUT:-0}" != 1 ]; then
  impls="jax"; python3 -c "import warp" 2>/dev/null && impls="${IMPLS:-jax warp}"
  timeout "${T_BENCH:-400}" python3 benchmarks/bench.py --mode ${MODES:-closed_loop ceiling} --impl $impls \
    --batch $BATCHES ${BENCH_ARGS:-} --out "$WORK" 2>&1 | grep -v Warning | tee "$WORK/bench.log"
fi
for name in ${SWEEPS:-}; do
  timeout "${T_SWEEP:-120}" python3 -m mjx_regrasp.cli sweep "sweeps/$name.toml" --out "$WORK/$name" \
    --no-progress ${SWEEP_ARGS:-} 2>&1 | grep -v Warning | tee "$WORK/$name.log"
done
echo done
