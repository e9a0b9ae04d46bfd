# Issue 14's throughput table: closed loop against its physics ceiling, both MJX backends,
# then the paper sweep on both (statistical agreement of jax and warp on the GPU).
V1="--set gait.max_visits=1"
bench warp 250 --mode closed_loop ceiling controller --impl warp --batch 16384 65536 $V1
bench jax 160 --mode closed_loop ceiling --impl jax --batch 16384 $V1
sweep paper_warp 70 sweeps/paper.toml --set sim.impl=warp
sweep paper_jax 60 sweeps/paper.toml --set sim.impl=jax
