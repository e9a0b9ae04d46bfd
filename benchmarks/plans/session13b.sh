# Second call of the 2026-12-19 session: the paper sweep on jax (against session13a's warp:
# issue 14's backend agreement), then issue 13's one-cycle shapes targets at 128 episodes a
# point for spheres, ellipsoids and capsules (one jax compile per shape; 128/128 has a Wilson
# lower bound of 0.971, 64/64 only 0.943, below the 95 % target).
sweep paper_jax 130 sweeps/paper.toml --set sim.impl=jax
sed -e '/"cylinder"/d' -e '/"egg"/d' -e 's/^values = \[1, 3\]$/values = [1]/' sweeps/shapes.toml > "$WORK/shapes1.toml"
grep -c '^  \["' "$WORK/shapes1.toml"; grep -n '^values = \[1\]' "$WORK/shapes1.toml"
sweep shapes1 330 "$WORK/shapes1.toml" --set sim.impl=jax --set episodes_per_point=128
