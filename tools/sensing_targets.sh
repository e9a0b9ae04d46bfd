#!/usr/bin/env bash
# The realistic-sensing cases (a-f, docs/results.md): one `mjx-regrasp episode` run per case, N
# noisy episodes each (default 64, the e case N_E, default 8: 36 gait cycles) on sim.impl=IMPL
# (default mujoco: C MuJoCo on all cores around the batched controller, the faster CPU
# backend, the same statistics as MJX; on a GPU: IMPL=warp N=256 N_E=256).
# Usage: bash tools/sensing_targets.sh OUTDIR [CASE ...]   (default: every case)
# EXTRA="--set KEY=VALUE ..." is added to every case (e.g. another physics or estimator setting).
set -euo pipefail
OUT=${1:?OUTDIR}; shift
MJX=${MJX:-.venv/bin/mjx-regrasp}
N=${N:-64}
IMPL=${IMPL:-mujoco}
POSE="--set noise.object_pos_std_m=0.001 --set noise.object_rot_std_rad=0.01"
BIAS="--set noise.object_pos_bias_m=0.002 --set noise.object_rot_bias_rad=0.02 --set noise.joint_angle_bias_rad=0.02"
SPEED="--set gait.move_speed_rad_s=0.1090830782496456"   # 5 deg over 80 cycles of 10 ms
# case d's gait for large steps (docs/results.md, "Case d by the finger order"): RETURN on, the
# thumb's visit first (three fingers on one side, the weak visit, before any carry) and the
# fore finger second (in the paper's order two steps of carry drive its abduction onto its limit).
# d6p / d10p: the paper's gait (no RETURN, order R M F T); d6r / d10r: RETURN, the paper's order.
ADAPT='--set gait.reposition=true --set gait.order=["th","ff","rf","mf"]'
declare -A CASES=(
  [a]="$POSE"
  [a_raw]="$POSE --set estimator.enabled=false"
  [b]="$POSE $BIAS"
  [c]="$POSE --set noise.vision_rate_hz=30 --set noise.vision_latency_cycles=3"
  [d2]="$SPEED $ADAPT --set gait.rotation_step_rad=0.034907"
  [d6]="$SPEED $ADAPT --set gait.rotation_step_rad=0.113446"
  [d10]="$SPEED $ADAPT --set gait.rotation_step_rad=0.174533"
  [d6p]="$SPEED --set gait.rotation_step_rad=0.113446"
  [d10p]="$SPEED --set gait.rotation_step_rad=0.174533"
  [d6r]="$SPEED --set gait.rotation_step_rad=0.113446 --set gait.reposition=true"
  [d10r]="$SPEED --set gait.rotation_step_rad=0.174533 --set gait.reposition=true"
  [f]=""
  [e]="--set gait.cycles=36 --set gait.reposition=true --set episode.log_every=50"
)
names=("$@"); [ ${#names[@]} -gt 0 ] || names=(a a_raw b c d2 d6 d10 d6p d10p d6r d10r f e)
mkdir -p "$OUT"
for c in "${names[@]}"; do
  n=$N; [ "$c" = e ] && n=${N_E:-8}
  rm -rf "${OUT:?}/$c"
  start=$(date +%s)
  # shellcheck disable=SC2086
  $MJX episode --out "$OUT/$c" --set sim.impl="$IMPL" --set episode.batch="$n" ${CASES[$c]} ${EXTRA:-} 2>&1 \
    | grep -v Warning | tail -4
  echo "case $c: $n episodes, $(( $(date +%s) - start )) s" | tee -a "$OUT/times.txt"
done
