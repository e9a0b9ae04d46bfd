"""The same controller, sensors and scoring driving C MuJoCo (`mujoco.mj_step`), one episode
in a sequential loop: the CPU cross-check of the MJX results and the timing baseline."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from . import scene as scene_mod
from .episode import Episode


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


def run_episode(ep: Episode, index: int = 0):
    """Returns (final EpisodeState, stacked log rows), as Episode.run does for MJX."""
    sc = ep.scene
    m = sc.mj_model
    md = scene_mod.mj_reset(sc)
    s = jax.jit(ep.init)(MjView.of(md), jnp.asarray(index))
    control, finish = jax.jit(ep.control), jax.jit(ep.finish)
    rows = []
    for t in range(ep.n_cycles):
        ctrl, z, info, obs = control(s)
        md.ctrl[sc.index.actuators] = np.asarray(z)
        md.eq_active[sc.index.hold_weld] = int(t < ep.schedule.fixed)
        for _ in range(sc.cfg.sim.substeps):
            mujoco.mj_step(m, md)
        s, row = finish(s, MjView.of(md), ctrl, info, obs)
        if t % ep.log_every == ep.log_every - 1:
            rows.append(row)
    log = jax.tree.map(lambda *x: jnp.stack(x), *rows)
    return s, log
