"""Batched rollouts: an episode of a batch depends on its index alone; keys come from (seed, episode)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from presets import HOLD_BATCH, HOLD_CYCLES, HOLD_FIXED_CYCLES, HOLD_SEED

from mjx_regrasp.config import load_config
from mjx_regrasp.world import rollout
from mjx_regrasp.world import scene as scene_mod

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


@pytest.fixture(scope="module")
def scene():
    """The hold job's scene: the default config on MJX-JAX."""
    return scene_mod.make_scene(load_config(overrides=["sim.impl=jax"]))


def test_an_episode_of_a_batch_depends_on_its_index_alone(scene):
    """One vmapped program (the shape every batch of a run has): each episode's trace is the
    same, bit for bit, wherever it sits in the batch and whichever episodes sit beside it (the
    batch in another order, and the batch of four copies of it). A batching bug (one episode's
    noise or state leaking into another, a key taken from the lane instead of the index) moves
    values far more. Across program shapes float32 agrees only to tolerances
    (tests/backends/test_sweep_backends.py)."""
    batched = rollout.make_batched_hold(scene, HOLD_FIXED_CYCLES, HOLD_CYCLES, HOLD_SEED)  # the CLI hold job's
    d0 = scene_mod.reset(scene, HOLD_BATCH)
    trace = batched(d0, jnp.arange(HOLD_BATCH))
    for order in ([2, 3, 1, 0], [1, 1, 1, 1]):
        for a, b in zip(jax.tree.leaves(trace), jax.tree.leaves(batched(d0, jnp.asarray(order)))):
            np.testing.assert_array_equal(np.asarray(a)[order], np.asarray(b))
    # different episodes got different noise on the same physics
    assert not np.allclose(np.asarray(trace.obs.contact_pos_m[0]), np.asarray(trace.obs.contact_pos_m[1]))
    np.testing.assert_array_equal(np.asarray(trace.true_force_n[0]), np.asarray(trace.true_force_n[1]))


def test_episode_keys_depend_only_on_seed_and_index():
    k = rollout.episode_key(5, jnp.asarray(11))
    np.testing.assert_array_equal(np.asarray(k), np.asarray(rollout.episode_key(5, jnp.asarray(11))))
    assert not np.array_equal(np.asarray(k), np.asarray(rollout.episode_key(5, jnp.asarray(12))))
    assert not np.array_equal(np.asarray(k), np.asarray(rollout.episode_key(6, jnp.asarray(11))))
