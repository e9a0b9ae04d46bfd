# First measuring call of the 2026-12-19 session (issue 14): the warp closed loop against its
# ceiling, the controller alone and the logged episode at batch 16384 (the split), the warp
# closed loop and ceiling at 65536 (does it fit, and the best batch), jax at 16384, then the
# paper sweep on warp (the backends' agreement needs plans/session13b.sh's jax sweep).
V1="--set gait.max_visits=1"
bench warp16k 150 --mode closed_loop ceiling controller logged --impl warp --batch 16384 $V1
bench warp65k 130 --mode closed_loop ceiling --impl warp --batch 65536 $V1
bench jax16k 160 --mode closed_loop ceiling controller --impl jax --batch 16384 $V1
sweep paper_warp 80 sweeps/paper.toml --set sim.impl=warp
