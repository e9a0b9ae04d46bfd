"""The same controller, sensors and scoring driving C MuJoCo (`mujoco.mj_step`), one episode
in a sequential loop: the CPU cross-check of the MJX results and the timing baseline.
Scripts that need a look inside the loop (scripts/gait_drift.py) pass `on_cycle`."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from . import scene as scene_mod
from .episode import Episode, EpisodeState
from .params import Params


class MjView(NamedTuple):
    """The mjx.Data fields that sensors and scoring read, taken from an MjData."""

    qpos: jax.Array
    sensordata: jax.Array
    site_xpos: jax.Array
    xpos: jax.Array
    xquat: jax.Array

    @classmethod
    def of(cls, d: mujoco.MjData) -> MjView:
        return cls(*(jnp.asarray(getattr(d, f)) for f in cls._fields))


def run_episode(ep: Episode, index: int, params: Params, model: mujoco.MjModel | None = None,
                on_cycle: Callable[[int, EpisodeState, mujoco.MjData], bool] | None = None):
    """Returns (final EpisodeState, stacked log rows), as Episode.run does for MJX.

    `model`: a C MuJoCo model to step instead of the scene's (an edited copy, e.g. other
    gravity); `on_cycle(t, state, data)` is called after every control cycle and stops the
    episode early by returning True."""
    sc = ep.scene
    m = sc.mj_model if model is None else model
    md = scene_mod.mj_reset(sc)
    s = jax.jit(ep.init)(MjView.of(md), jnp.asarray(index), params)
    control, finish = jax.jit(ep.control), jax.jit(ep.finish)
    rows = []
    for t in range(ep.n_cycles):
        ctrl, z, info, obs = control(s, params)
        md.ctrl[sc.index.actuators] = np.asarray(z)
        md.eq_active[sc.index.hold_weld] = int(t < ep.schedule.fixed)
        for _ in range(sc.cfg.sim.substeps):
            mujoco.mj_step(m, md)
        s, row = finish(s, MjView.of(md), ctrl, info, obs)
        if t % ep.log_every == ep.log_every - 1:
            rows.append(row)
        if on_cycle is not None and on_cycle(t, s, md):
            break
    log = jax.tree.map(lambda *x: jnp.stack(x), *rows) if rows else None
    return s, log
