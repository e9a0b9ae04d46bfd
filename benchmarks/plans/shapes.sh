# Issue 13's shapes sweep at GPU size: every shape at five sizes, one gait cycle and three
# (gait.reposition), 256 noisy episodes a point, impl=jax (object keys are batched model
# fields there: one compile per shape and gait, the egg one per size; warp would compile
# each of the 50 points). About 18 compile groups of ~60 s: more than one call's 10 minutes,
# so the store resumes: run this plan again on the same warm machine until plan.log says
# the sweep's rc is 0 (each call packs what is done into results.tgz).
sweep shapes 540 sweeps/shapes.toml --set sim.impl=jax --set episodes_per_point=256 --resume
