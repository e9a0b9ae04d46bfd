# Which of the scene's solver settings costs how much: the warp ceiling at one batch with
# one setting changed at a time, then the paper sweep under the cheapest candidates (does
# the result change?) and the issue-12 sensing sweeps at GPU size.
V1="--set gait.max_visits=1"
B="--mode ceiling --impl warp --batch 16384 $V1"
bench c_default 45 $B
bench c_iter10 45 $B --set sim.solver_iterations=10
bench c_iter5 45 $B --set sim.solver_iterations=5
bench c_ls5 45 $B --set sim.ls_iterations=5
bench c_pyramidal 45 $B --set sim.cone=pyramidal
bench c_impratio1 45 $B --set sim.impratio=1
bench c_njmax96 45 $B --set sim.constraints_per_world=96 --set sim.contacts_per_world=16
sweep paper_iter10 60 sweeps/paper.toml --set sim.impl=warp --set sim.solver_iterations=10
sweep paper_pyramidal 60 sweeps/paper.toml --set sim.impl=warp --set sim.cone=pyramidal
sweep tracking 60 sweeps/tracking.toml --set sim.impl=warp --set episodes_per_point=256
