"""MJX (impl 'jax' or 'warp'): the whole episode as one lax.scan of control, physics and
finish, vmapped over the episodes and jitted with the episode axis sharded over the devices.

Two builders: `build_stacked` (impl 'jax': the model variants of a sweep stacked, each
episode builds its initial grasp from its own model inside the program, optional
per-episode drawn values) and `build_single` (impl 'warp', which cannot stack models: one
model, the initial grasps from `scene.reset`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import numpy as np

from mjx_regrasp.backends.models import ModelStack, stack_models
from mjx_regrasp.backends.xla import compiler_options, episode_sharding
from mjx_regrasp.config import Config, ConfigError
from mjx_regrasp.world import randomize
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode, EpisodeState, LogRow
from mjx_regrasp.world.params import Params


def run_episode(ep: Episode, d0, episode, params: Params, model=None, ctrl0=None) -> tuple[EpisodeState, LogRow]:
    """One episode under lax.scan: (final state, decimated log of n_logs rows). Per cycle the
    episode's control, the weld switch of the fixed phase and the substeps on MJX, its finish.
    `model` (one episode's slice of a batched model) replaces the scene's for the physics;
    `ctrl0` is then that model's initial servo targets."""

    cycle = closed_loop_cycle(ep, params, model)

    def block(s, _):
        s, rows = jax.lax.scan(cycle, s, None, length=ep.log_every)
        return s, jax.tree.map(lambda x: x[-1], rows)

    return jax.lax.scan(block, ep.init(d0, episode, params, ctrl0), None, length=ep.n_logs)


def closed_loop_cycle(ep: Episode, params: Params, model=None):
    """One control cycle as a lax.scan body, (state, None) -> (state, log row): the episode's
    control, the weld switch of the fixed phase, the substeps on MJX, its finish."""

    def cycle(s: EpisodeState, _):
        dec, z = ep.control(s, params)
        d = scene_mod.set_object_fixed(ep.scene, s.data, s.t < ep.schedule.fixed)
        return ep.finish(s, scene_mod.step(ep.scene, d, z, model), dec)

    return cycle


@dataclasses.dataclass(frozen=True, eq=False)
class MjxBatch:
    """A Backend: `fn(episodes, params, *inputs(variants), *draws)` compiled once."""

    cfg: Config
    episode: Episode
    padded: int
    with_log: bool
    fn: Callable
    inputs: Callable[[list[int]], tuple]
    randomized: tuple = ()

    def run(self, episodes, params: Params, variants: list[int], draws=None):
        extra = () if not self.randomized else (np.asarray(draws, np.float32),)
        return self.fn(episodes, params, *self.inputs(variants), *extra)


def _keep(with_log: bool):
    return (lambda s, log: (s.score, log)) if with_log else (lambda s, log: (s.score, None))


def build_stacked(variants: list[Config], padded: int, with_log: bool, randomized: tuple = ()) -> MjxBatch:
    """impl 'jax': every variant (object/grasp values) compiled by MuJoCo and its differing
    mjx.Model leaves stacked; `randomized` (a sweep's [randomize]): each episode's own drawn
    values, an extra (padded, R) input."""
    cfg = variants[0]
    scenes = [scene_mod.make_scene(c) for c in variants]
    models: ModelStack = stack_models(scenes)
    sc = scenes[0]
    ep = Episode(sc, cfg)  # the controller and schedule do not depend on model keys
    geom, body = sc.mj_model.geom(scene_mod.OBJECT_GEOM).id, sc.mj_model.body(scene_mod.OBJECT_BODY).id
    keep = _keep(with_log)
    shard = episode_sharding(cfg.sim.impl)
    put = (lambda x: x) if shard is None else (lambda x: jax.device_put(x, shard))

    def run_one(e, p, leaves, qpos0, ctrl0, rand=None):
        model = models.build(leaves)
        if randomized:
            model = randomize.apply_mjx(model, randomized, rand, geom, body)
        d = scene_mod.initial_data(sc, model, qpos0, ctrl0)
        return keep(*run_episode(ep, d, e, p, model=model, ctrl0=ctrl0))

    fn = jax.jit(jax.vmap(run_one), in_shardings=shard, out_shardings=shard, compiler_options=compiler_options(cfg.sim))
    return MjxBatch(cfg, ep, padded, with_log, fn, lambda rows: put(models.select(rows)), randomized)


def build_single(variants: list[Config], padded: int, with_log: bool, randomized: tuple = ()) -> MjxBatch:
    """impl 'warp' (one model per program): the scene's model, initial grasps from scene.reset."""
    cfg = variants[0]
    if len(variants) > 1:
        raise ConfigError(f"sim.impl={cfg.sim.impl!r}: model variants cannot share one program")
    if randomized:
        raise ConfigError(f"[randomize] needs sim.impl 'jax' or 'mujoco' in a sweep, got {cfg.sim.impl!r}")
    sc = scene_mod.make_scene(cfg)
    ep = Episode(sc, cfg)
    keep = _keep(with_log)
    shard = episode_sharding(cfg.sim.impl)
    d0 = scene_mod.reset(sc, padded) if shard is None else jax.device_put(scene_mod.reset(sc, padded), shard)

    def run_one(e, p, d):
        return keep(*run_episode(ep, d, e, p))

    fn = jax.jit(jax.vmap(run_one), in_shardings=shard, out_shardings=shard, compiler_options=compiler_options(cfg.sim))
    return MjxBatch(cfg, ep, padded, with_log, fn, lambda _rows: (d0,))
