#!/usr/bin/env bash
# One GPU session's measurements, in one command (the device machine's warm window is short).
# Needs mujoco and mujoco-mjx (and warp-lang for impl=warp) on the GPU machine: if they are
# missing, the wheels that benchmarks/gpu_wheels.sh put in .gpu/ are installed first.
#
# Usage on the GPU machine, from the repo root:
#   OUT=/some/dir bash benchmarks/gpu_session.sh benchmarks/plans/PLAN.sh
# A plan is a bash file of steps, each a call of
#   bench NAME SECONDS BENCH_ARGS...     `mjx-regrasp bench`, results in NAME/ (its own json)
#   sweep NAME SECONDS SWEEP_FILE ARGS... `mjx-regrasp sweep`, store in NAME/
#   step NAME SECONDS COMMAND...          any command; $WORK is the packed folder
# Each step has its own time limit, so one slow step cannot eat the rest. Everything (bench
# json and logs, each sweep's summary.csv, episodes table, manifest) is packed into
# $OUT/results.tgz after every step (a call brings back at most 8 files).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
: "${OUT:?set OUT}"
PLAN=${1:?usage: OUT=DIR bash benchmarks/gpu_session.sh PLAN.sh}
WORK=/tmp/gpu_out; mkdir -p "$WORK"
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  [ -f .gpu/small/install.sh ] || { echo "no mujoco here and no .gpu/ wheels: run benchmarks/gpu_wheels.sh" >&2; exit 2; }
  bash .gpu/small/install.sh
fi
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, mujoco.mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
  python3 -c "import warp; print('warp', warp.__version__)" 2>&1 | tail -1
  git log -1 --format='commit %H %s' 2>/dev/null; git status --short | head -5; } | tee "$WORK/gpu.txt"
pack() { tar czf "$OUT/results.tgz" -C "$WORK" --exclude='*.npz' --exclude=chunks . ; cp "$WORK"/*.log "$WORK/gpu.txt" "$OUT/" 2>/dev/null; true; }
trap pack EXIT
bench() {
  local name=$1 t=$2; shift 2
  echo "== bench $name ($t s): $*" | tee -a "$WORK/plan.log"
  timeout "$t" python3 benchmarks/bench.py "$@" --out "$WORK/$name" 2>&1 | grep -v Warning | tee "$WORK/$name.log"
  echo "== rc ${PIPESTATUS[0]}" | tee -a "$WORK/plan.log"; pack
}
sweep() {
  local name=$1 t=$2 file=$3; shift 3
  echo "== sweep $name ($t s): $file $*" | tee -a "$WORK/plan.log"
  local t0=$SECONDS
  timeout "$t" python3 -m mjx_regrasp.cli sweep "$file" --out "$WORK/$name" --no-progress "$@" 2>&1 \
    | grep -v Warning | tee "$WORK/$name.log"
  echo "== rc ${PIPESTATUS[0]} in $((SECONDS - t0)) s" | tee -a "$WORK/plan.log"; pack
}
step() {
  local name=$1 t=$2; shift 2
  echo "== step $name ($t s): $*" | tee -a "$WORK/plan.log"
  local t0=$SECONDS
  timeout "$t" "$@" 2>&1 | grep -v Warning | tee "$WORK/$name.log"
  echo "== rc ${PIPESTATUS[0]} in $((SECONDS - t0)) s" | tee -a "$WORK/plan.log"; pack
}
source "$PLAN"
echo done | tee -a "$WORK/plan.log"
