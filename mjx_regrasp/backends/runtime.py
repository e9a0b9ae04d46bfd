"""The one place that turns an Episode into a compiled batch program: jit(vmap(run)) with
the episode axis sharded over the devices, per-episode traced params, per-episode model
variants (impl 'jax'), and a cache of compiled programs for notebooks and sweeps. With
sim.impl = "mujoco" the same Program runs C MuJoCo physics on a thread pool around the
same jitted, vmapped controller (mujoco_driver.BatchDriver).

    prog = runtime.program(variant_cfgs, padded=64, with_log=False, programs=cache)
    acc, log = runtime.execute(prog, episodes, params_rows, variant_rows)

Used by `experiments.run_batch`, `sweep.run_sweep` and the benchmark alike, so they time and
run the same program. JAX's persistent compilation cache (`enable_compilation_cache`) saves
the compile across processes; within one process a second lowering of the same function
names its private functions differently and gets another cache key, so `programs` (a dict
kept by the caller) holds compiled programs by `program_key`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.backends.c_mujoco import BatchDriver
from mjx_regrasp.backends.models import stack_models
from mjx_regrasp.backends.xla import (  # noqa: F401
    compiler_options,
    enable_compilation_cache,
    episode_sharding,
    init_distributed,
    padded_size,
)
from mjx_regrasp.config import Config, ConfigError, is_traced, to_dict
from mjx_regrasp.world import randomize
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode
from mjx_regrasp.world.params import Params, broadcast
from mjx_regrasp.world.scene import resolve_impl


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def static_values(cfg: Config) -> dict[str, Any]:
    """Every config value compiled into the episode program (all but the traced ones)."""
    return {k: v for k, v in _flatten(to_dict(cfg)).items() if not is_traced(k)}


def program_key(variants: list[Config], padded: int, with_log: bool, n_devices: int | None = None,
                start: str = "stacked", randomized: tuple = ()) -> str:
    """What a compiled program depends on: the non-traced config of every model variant in
    order (the first one's sim, gait, episode... are the group's), the batch shape, whether
    it returns the log, how episodes start, and the device count."""
    return json.dumps({"variants": [static_values(c) for c in variants], "padded": padded, "log": with_log,
                       "start": start, "devices": jax.local_device_count() if n_devices is None else n_devices,
                       "randomized": [dataclasses.asdict(a) for a in randomized]}, sort_keys=True)


@dataclasses.dataclass(frozen=True, eq=False)
class Program:
    """fn(episodes (P,), params (P, ...), *inputs(variant_rows)) -> (accumulators, log or None)."""

    cfg: Config  # the group's static config (the first variant's)
    episode: Episode
    padded: int
    with_log: bool
    fn: Callable
    inputs: Callable[[list[int]], tuple]
    shared_params: bool = False  # params without a leading episode axis, one set for all
    randomized: tuple = ()  # randomize.Axis: per-episode model values, an extra (P, R) input


START = ("stacked", "reset")  # "reset": params shared by the batch (one Params, no leading axis)


def build_program(variants: list[Config], padded: int, with_log: bool, start: str = "stacked",
                  randomized: tuple = ()) -> Program:
    """Compile-ready program for model variants of one static config.

    jax, start="stacked": every variant (object/grasp values) is compiled by MuJoCo and
    stacked; each episode builds its initial grasp from its own model inside the program
    (sweeps). start="reset" (one variant, `run_batch`): the initial grasps come from
    scene.reset as an input, the scene's model is the program's. warp: one model, reset.
    `randomized` (sweep files' [randomize]): each episode's own friction/mass, an extra input
    of the program (impl 'jax' stacked and 'mujoco')."""
    if start not in START:
        raise ValueError(f"start: expected one of {START}, got {start!r}")
    cfg = variants[0]
    if randomized and (cfg.sim.impl == "warp" or start == "reset"):
        raise ConfigError(f"[randomize] needs sim.impl 'jax' or 'mujoco' in a sweep, got {cfg.sim.impl!r}")
    if cfg.sim.impl == "mujoco":
        scenes = [scene_mod.make_scene(c) for c in variants]
        driver = BatchDriver(Episode(scenes[0], cfg), scenes)

        shared = start == "reset"  # run_batch's form: one Params for the batch

        m0 = scenes[0].mj_model
        geom, body = m0.geom(scene_mod.OBJECT_GEOM).id, m0.body(scene_mod.OBJECT_BODY).id

        def run_c(e, p, rows, rand=None):
            models = None if not randomized else [
                randomize.apply_mj(scenes[r].mj_model, randomized, rand[i], geom, body) for i, r in enumerate(rows)]
            s, log = driver.run(e, broadcast(p, len(e)) if shared else p, rows, with_log, models=models)
            return s.score, log

        return Program(cfg, driver.ep, padded, with_log, run_c, lambda rows: (list(rows),), shared_params=shared,
                       randomized=randomized)
    shard = episode_sharding(cfg.sim.impl)
    put = (lambda x: x) if shard is None else (lambda x: jax.device_put(x, shard))
    keep = (lambda s, log: (s.score, log)) if with_log else (lambda s, log: (s.score, None))
    if cfg.sim.impl != "jax" or start == "reset":
        if len(variants) > 1:
            raise ConfigError(f"sim.impl={cfg.sim.impl!r}: model variants cannot share one program")
        sc = scene_mod.make_scene(cfg)
        ep = Episode(sc, cfg)

        def run_one(e, p, d):
            return keep(*ep.run(d, e, p))

        d0 = put(scene_mod.reset(sc, padded))
        # run_batch's form (start="reset"): one Params for the whole batch, as it has always
        # been (a notebook's traced change still reuses the program)
        in_p = None if start == "reset" else 0
        fn = jax.jit(jax.vmap(run_one, in_axes=(0, in_p, 0)),
                     in_shardings=None if shard is None else (shard, None if in_p is None else shard, shard),
                     out_shardings=shard, compiler_options=compiler_options(cfg.sim))
        return Program(cfg, ep, padded, with_log, fn, lambda _rows: (d0,), shared_params=start == "reset")
    scenes = [scene_mod.make_scene(c) for c in variants]
    models = stack_models(scenes)
    sc = scenes[0]
    ep = Episode(sc, cfg)  # the controller and schedule do not depend on model keys

    geom, body = sc.mj_model.geom(scene_mod.OBJECT_GEOM).id, sc.mj_model.body(scene_mod.OBJECT_BODY).id

    def run_one(e, p, leaves, qpos0, ctrl0, rand=None):
        model = models.build(leaves)
        if randomized:
            model = randomize.apply_mjx(model, randomized, rand, geom, body)
        d = scene_mod.initial_data(sc, model, qpos0, ctrl0)
        return keep(*ep.run(d, e, p, model=model, ctrl0=ctrl0))

    fn = jax.jit(jax.vmap(run_one), in_shardings=shard, out_shardings=shard,
                 compiler_options=compiler_options(cfg.sim))
    return Program(cfg, ep, padded, with_log, fn, lambda rows: put(models.select(rows)), randomized=randomized)


def program(variants: list[Config], padded: int, with_log: bool, programs: dict | None = None,
            start: str = "stacked", randomized: tuple = ()) -> Program:
    """programs[key] if a program with the same key was built before, else a new one (kept
    in `programs` when it is a dict). `sim.impl = "auto"` is resolved here at the latest."""
    variants = [resolve_impl(c) for c in variants]
    key = program_key(variants, padded, with_log, start=start, randomized=randomized)
    prog = None if programs is None else programs.get(key)
    if prog is None:
        prog = build_program(variants, padded, with_log, start, randomized)
        if programs is not None:
            programs[key] = prog
    return prog


def execute(prog: Program, episodes, params: Params, variant_rows: list[int], randomized=None):
    """Run up to `prog.padded` episodes: indices (n,), params with leading axis n (one set
    without it where `prog.shared_params`), the model variant of each, and (a program with
    `randomized` axes) each episode's drawn values (n, R). Pads to the program's shape
    (repeating the last episode) and trims back; returns (accumulators, log or None) as
    numpy arrays of n rows."""
    episodes = np.asarray(episodes)
    n = len(episodes)
    if not 0 < n <= prog.padded:
        raise ValueError(f"execute: {n} episodes for a program of {prog.padded}")
    pad = np.concatenate([np.arange(n), np.full(prog.padded - n, n - 1)]).astype(int)
    rows = [variant_rows[i] for i in pad]
    p = params if prog.shared_params else jax.tree.map(lambda a: jnp.asarray(a)[pad], params)
    extra = ()
    if prog.randomized:
        if randomized is None or np.shape(randomized) != (n, len(prog.randomized)):
            raise ValueError(f"execute: the program draws {len(prog.randomized)} values per episode; "
                             f"got {None if randomized is None else np.shape(randomized)}")
        extra = (np.asarray(randomized)[pad] if prog.cfg.sim.impl == "mujoco"
                 else jnp.asarray(np.asarray(randomized)[pad], jnp.float32),)
    out = jax.block_until_ready(prog.fn(jnp.asarray(episodes[pad]), p, *prog.inputs(rows), *extra))
    return jax.tree.map(lambda a: np.asarray(a)[:n], out)
