# Second call of the 2026-12-15 GPU session: the jax ceiling and the jax paper sweep (the
# first call ran out of time there), then which solver setting costs how much of the warp
# ceiling at batch 16384, one setting changed at a time.
V1="--set gait.max_visits=1"
bench jaxceil 150 --mode ceiling --impl jax --batch 16384 $V1
sweep paper_jax 120 sweeps/paper.toml --set sim.impl=jax
B="--mode ceiling --impl warp --batch 16384 $V1"
bench c_default 45 $B
bench c_iter10 45 $B --set sim.solver_iterations=10
bench c_pyramidal 45 $B --set sim.cone=pyramidal
bench c_impratio1 45 $B --set sim.impratio=1
bench c_njmax96 45 $B --set sim.constraints_per_world=96 --set sim.contacts_per_world=16
