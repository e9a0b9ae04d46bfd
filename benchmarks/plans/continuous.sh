# Issue 12's case e at GPU size: 720 deg (36 gait cycles, gait.reposition), 256 noisy
# episodes, impl=warp.
step sensing_e 560 env MJX="python3 -m mjx_regrasp.cli" IMPL=warp N_E=256 \
  bash scripts/sensing_targets.sh "$WORK/sensing_e" e
