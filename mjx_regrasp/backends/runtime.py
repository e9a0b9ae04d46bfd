"""The one place that turns model variants of one static config into a compiled batch
program (a `base.Backend`, one builder per backend), keeps compiled programs for notebooks
and sweeps, and runs up to a program's batch of episodes (padding and trimming).

    prog = runtime.program(variant_cfgs, padded=64, with_log=False, programs=cache)
    score, log = runtime.execute(prog, episodes, params_rows, variant_rows)

Used by `experiments.run_batch`, `sweep.run_sweep` and the benchmark alike, so they time and
run the same program. JAX's persistent compilation cache (`xla.enable_compilation_cache`)
saves the compile across processes; within one process a second lowering of the same
function names its private functions differently and gets another cache key, so `programs`
(a dict kept by the caller) holds compiled programs by `program_key`.
"""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.backends import c_mujoco, mjx
from mjx_regrasp.backends.base import Backend  # noqa: F401 (what program() returns)
from mjx_regrasp.backends.xla import padded_size  # noqa: F401 (the batch shape callers plan with)
from mjx_regrasp.config import Config, static_values
from mjx_regrasp.world.params import Params
from mjx_regrasp.world.scene import resolve_impl

BUILDERS = {"jax": mjx.build_stacked, "warp": mjx.build_single, "mujoco": c_mujoco.build}
# the most programs a `programs` cache keeps, the least recently used going first: each compiled
# program holds its own memory mappings (about 1,600 for the C MuJoCo controller on the CPU), and
# Linux gives a process 65,530 (vm.max_map_count); past about 38 programs LLVM cannot map the
# next one ("Cannot allocate memory") while RAM is free
MAX_KEPT = 16


def program_key(variants: list[Config], padded: int, with_log: bool, n_devices: int | None = None,
                randomized: tuple = ()) -> str:
    """What a compiled program depends on: the non-traced config of every model variant in
    order (the first one's sim, gait, episode... are the group's), the batch shape, whether
    it returns the log, the drawn axes and the device count."""
    return json.dumps({"variants": [static_values(c) for c in variants], "padded": padded, "log": with_log,
                       "devices": jax.local_device_count() if n_devices is None else n_devices,
                       "randomized": [dataclasses.asdict(a) for a in randomized]}, sort_keys=True)


def program(variants: list[Config], padded: int, with_log: bool, programs: dict | None = None,
            randomized: tuple = ()) -> Backend:
    """programs[key] if a program with the same key was built before, else a new one from its
    backend's builder (kept in `programs` when it is a dict, at most MAX_KEPT of them). `sim.impl
    = "auto"` is resolved here at the latest."""
    variants = [resolve_impl(c) for c in variants]
    if variants[0].sim.impl == "mujoco":
        padded = None  # any batch: the controller runs in fixed blocks
    key = program_key(variants, padded, with_log, randomized=randomized)
    prog = None if programs is None else programs.get(key)
    if prog is None:
        prog = BUILDERS[variants[0].sim.impl](variants, padded, with_log, randomized)
    if programs is not None:
        programs.pop(key, None)
        while len(programs) >= MAX_KEPT:
            programs.pop(next(iter(programs)))
        programs[key] = prog  # the newest last
    return prog


def execute(prog: Backend, episodes, params: Params, variant_rows: list[int], randomized=None):
    """Run up to `prog.padded` episodes: indices (n,), params with leading axis n, the model
    variant of each, and (a program with `randomized` axes) each episode's drawn values
    (n, R). Pads to the program's shape (repeating the last episode) and trims back; returns
    (scores, logs or None) as numpy arrays of n rows."""
    episodes = np.asarray(episodes)
    n = len(episodes)
    size = n if prog.padded is None else prog.padded
    if not 0 < n <= size:
        raise ValueError(f"execute: {n} episodes for a program of {size}")
    pad = np.concatenate([np.arange(n), np.full(size - n, n - 1)]).astype(int)
    p = jax.tree.map(lambda a: jnp.asarray(a)[pad], params)
    draws = None
    if prog.randomized:
        if randomized is None or np.shape(randomized) != (n, len(prog.randomized)):
            raise ValueError(f"execute: the program draws {len(prog.randomized)} values per episode; "
                             f"got {None if randomized is None else np.shape(randomized)}")
        draws = np.asarray(randomized)[pad]
    out = jax.block_until_ready(prog.run(jnp.asarray(episodes[pad]), p, [variant_rows[i] for i in pad], draws))
    return jax.tree.map(lambda a: np.asarray(a)[:n], out)
