"""Batched rollouts: vmap over episodes equals single runs; keys come from (seed, episode)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.world import rollout
from mjx_regrasp.world import scene as scene_mod

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

FIXED, HOLD, SEED = 5, 10, 3
# In float64 a batched and an unbatched run agree to the constraint solver's stopping
# tolerance, which is relative: 1.6e-7 N at worst on one machine, 1.7e-6 N on a 5.49 N force
# (3.1e-7 of it) on another (AMD EPYC; same jax, mujoco 4.1.0). A batching bug
# (one episode's noise or state leaking into another) moves values by far more.
# In float32 the contact solve amplifies XLA's reordered sums to ~1e-2 N over 15 cycles, so
# the check is made in x64.
VMAP_TOL = 1e-6
VMAP_RTOL = 1e-6


def test_vmap_over_four_episodes_equals_four_single_runs(scene64):
    with jax.enable_x64(True):
        batched = rollout.make_batched_hold(scene64, FIXED, HOLD, SEED)
        tb = batched(scene_mod.reset(scene64, 4), jnp.arange(4))
        single = jax.jit(lambda d, e: rollout.hold_rollout(scene64, d, e, FIXED, HOLD, SEED))
        d1 = scene_mod.reset(scene64)
        for e in range(4):
            ts = single(d1, jnp.asarray(e))
            for a, b in zip(jax.tree.leaves(ts), jax.tree.leaves(tb)):
                np.testing.assert_allclose(np.asarray(a), np.asarray(b[e]), atol=VMAP_TOL, rtol=VMAP_RTOL)
        # different episodes got different noise on the same physics
        assert not np.allclose(np.asarray(tb.obs.contact_pos_m[0]), np.asarray(tb.obs.contact_pos_m[1]))
        np.testing.assert_allclose(np.asarray(tb.true_force_n[0]), np.asarray(tb.true_force_n[1]), atol=VMAP_TOL)


def test_episode_keys_depend_only_on_seed_and_index():
    k = rollout.episode_key(5, jnp.asarray(11))
    np.testing.assert_array_equal(np.asarray(k), np.asarray(rollout.episode_key(5, jnp.asarray(11))))
    assert not np.array_equal(np.asarray(k), np.asarray(rollout.episode_key(5, jnp.asarray(12))))
    assert not np.array_equal(np.asarray(k), np.asarray(rollout.episode_key(6, jnp.asarray(11))))
