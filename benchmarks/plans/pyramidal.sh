# Third call of the 2026-12-15 GPU session: does the pyramidal cone (the warp ceiling's one
# big lever: +46 % at batch 16384) change the paper sweep? and the jax paper sweep (the
# backends' agreement); then the warp closed loop with the pyramidal cone at 65536.
V1="--set gait.max_visits=1"
sweep paper_pyramidal 80 sweeps/paper.toml --set sim.impl=warp --set sim.cone=pyramidal
sweep paper_jax 150 sweeps/paper.toml --set sim.impl=jax
bench warp_pyr 200 --mode closed_loop ceiling --impl warp --batch 65536 $V1 --set sim.cone=pyramidal
