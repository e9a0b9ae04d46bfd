# First call of the 2026-12-17 GPU session: the throughput table after the controller's
# analytic Jacobians and phase-gated blocks (issue 14: closed loop against its ceiling, both
# MJX backends, and the controller alone), then the paper sweep on both backends (the
# results unchanged: 99 % within both bounds, jax and warp agreeing).
V1="--set gait.max_visits=1"
bench warp 250 --mode closed_loop ceiling controller --impl warp --batch 16384 65536 $V1
bench jax 160 --mode closed_loop ceiling controller --impl jax --batch 16384 $V1
sweep paper_warp 70 sweeps/paper.toml --set sim.impl=warp
sweep paper_jax 60 sweeps/paper.toml --set sim.impl=jax
