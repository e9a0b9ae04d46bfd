"""Batched grasp-and-hold rollout: the simulation core's end-to-end job.

Phase 1 of the paper (object welded, fingers pressing to their grasp targets), then
release, then hold with the servo targets left where the grasp put them (no feedback
controller yet: that is the controller's job). Every random draw is keyed by
fold_in(fold_in(PRNGKey(seed), episode), cycle), so an episode's readings do not depend
on the batch it runs in.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import episode_key
from mjx_regrasp.world.scene import Scene
from mjx_regrasp.world.sensors import init as sensors_init
from mjx_regrasp.world.sensors import observe, true_contacts


class HoldTrace(NamedTuple):
    obs: Observation  # per cycle, noisy
    true_force_n: jax.Array  # (T, 4)
    object_pos_m: jax.Array  # (T, 3) true, palm frame
    fixed: jax.Array  # (T,) bool


def hold_rollout(scene: Scene, d0, episode: jax.Array, fixed_cycles: int, hold_cycles: int, seed: int) -> HoldTrace:
    """One episode (vmap it over `episode` and `d0` for a batch)."""
    key = episode_key(seed, episode)
    noise = params_mod.section_from_config(scene.cfg.noise)
    z = jnp.asarray(scene.ctrl0)
    n = fixed_cycles + hold_cycles

    def cycle(carry, t):
        d, sens = carry
        fixed = t < fixed_cycles
        d = scene_mod.set_object_fixed(scene, d, fixed)
        d = scene_mod.step(scene, d, z)
        sens, obs = observe(scene, sens, d, jax.random.fold_in(key, t), noise, t)
        force = true_contacts(scene, d).force_n
        pos, _ = scene_mod.object_pose_palm(scene, d)
        return (d, sens), HoldTrace(obs=obs, true_force_n=force, object_pos_m=pos, fixed=fixed)

    _, trace = jax.lax.scan(cycle, (d0, sensors_init(scene, d0, key, noise)), jnp.arange(n))
    return trace


def make_batched_hold(scene: Scene, fixed_cycles: int, hold_cycles: int, seed: int):
    """jit(vmap(hold_rollout)) over (data, episode index)."""
    fn = lambda d, e: hold_rollout(scene, d, e, fixed_cycles, hold_cycles, seed)  # noqa: E731
    return jax.jit(jax.vmap(fn))
