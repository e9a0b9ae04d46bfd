#!/usr/bin/env bash
# A GPU session's measurements in one command (the device machine's warm window is short).
# Needs mujoco and mujoco-mjx (and warp-lang for impl=warp) on the GPU machine: where they are
# missing, the wheels that benchmarks/gpu_wheels.sh put in .gpu/ are installed first.
#
#   OUT=/some/dir bash benchmarks/gpu_session.sh [MEASUREMENT ...]
#
# A measurement is NAME:IMPL[:BATCH] (no argument: the default list below):
#   split:IMPL:BATCH    closed loop, physics ceiling, controller alone and logged program
#   ceiling:IMPL:BATCH  closed loop against its ceiling
#   replay:IMPL:BATCH   closed loop, its own physics replayed (no controller), the ceiling
#   paper:IMPL          sweeps/paper.toml (1024 episodes)
#   shapes:IMPL:N       sweeps/shapes.toml over one gait cycle, N episodes a point
# Each has its own time limit (LIMIT_S, default 150 s), so one slow step cannot eat the rest.
# Everything written (bench json and logs, each sweep's summary.csv and manifest) is packed
# into $OUT/results.tgz after every step (a call brings back at most 8 files).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
: "${OUT:?set OUT}"
LIMIT_S=${LIMIT_S:-150}
V1="--set gait.max_visits=1"
DEFAULT="split:warp:16384 ceiling:warp:65536 split:jax:16384 ceiling:jax:65536 paper:warp paper:jax"
WORK=/tmp/gpu_out; mkdir -p "$WORK"
if ! python3 -c "import mujoco.mjx" 2>/dev/null; then
  [ -f .gpu/small/install.sh ] || { echo "no mujoco here and no .gpu/ wheels: run benchmarks/gpu_wheels.sh" >&2; exit 2; }
  mkdir -p /tmp/parts; for part in .gpu/p*/*; do [ -f "$part" ] && cp "$part" /tmp/parts/; done
  bash .gpu/small/install.sh
fi
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, mujoco.mjx; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
  python3 -c "import warp; print('warp', warp.__version__)" 2>&1 | tail -1
  git log -1 --format='commit %H %s' 2>/dev/null; git status --short | head -5; } | tee "$WORK/gpu.txt"
pack() { tar czf "$OUT/results.tgz" -C "$WORK" --exclude='*.npz' --exclude=chunks . ; cp "$WORK"/*.log "$WORK/gpu.txt" "$OUT/" 2>/dev/null; true; }
trap pack EXIT
run() {  # NAME COMMAND...
  local name=$1; shift
  echo "== $name ($LIMIT_S s): $*" | tee -a "$WORK/plan.log"
  local t0=$SECONDS
  timeout "$LIMIT_S" "$@" 2>&1 | grep -v Warning | tee "$WORK/$name.log"
  echo "== rc ${PIPESTATUS[0]} in $((SECONDS - t0)) s" | tee -a "$WORK/plan.log"; pack
}
for m in ${*:-$DEFAULT}; do
  IFS=: read -r what impl arg <<<"$m"
  case $what in
    split) run "split_${impl}_${arg}" python3 benchmarks/bench.py --mode closed_loop ceiling controller logged \
             --impl "$impl" --batch "$arg" $V1 --out "$WORK/split_${impl}_${arg}" ;;
    ceiling) run "ceiling_${impl}_${arg}" python3 benchmarks/bench.py --mode closed_loop ceiling --impl "$impl" \
               --batch "$arg" $V1 --out "$WORK/ceiling_${impl}_${arg}" ;;
    replay) run "replay_${impl}_${arg}" python3 benchmarks/bench.py --mode closed_loop replay ceiling --impl "$impl" \
              --batch "$arg" $V1 --out "$WORK/replay_${impl}_${arg}" ;;
    paper) run "paper_${impl}" python3 -m mjx_regrasp.study.cli sweep sweeps/paper.toml --out "$WORK/paper_${impl}" \
             --no-progress --set "sim.impl=$impl" ;;
    shapes) sed -e 's/^values = \[1, 3\]$/values = [1]/' sweeps/shapes.toml > "$WORK/shapes_one_cycle.toml"
            run "shapes_${impl}_${arg}" python3 -m mjx_regrasp.study.cli sweep "$WORK/shapes_one_cycle.toml" \
              --out "$WORK/shapes_${impl}" --no-progress --set "sim.impl=$impl" --set "episodes_per_point=$arg" ;;
    *) echo "unknown measurement $m (split, ceiling, replay, paper, shapes)" >&2; exit 2 ;;
  esac
done
echo done | tee -a "$WORK/plan.log"
