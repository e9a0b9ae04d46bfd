# Issue 12's targets at GPU size (256 noisy episodes per case, impl=warp), and issue 14's
# split of the warp closed loop (physics against controller against logging) at batch 16384.
V1="--set gait.max_visits=1"
bench split 150 --mode closed_loop controller logged ceiling --impl warp --batch 16384 $V1
step sensing 400 env MJX="python3 -m mjx_regrasp.cli" IMPL=warp N=256 \
  bash scripts/sensing_targets.sh "$WORK/sensing" f a b c d2 d6 d10
