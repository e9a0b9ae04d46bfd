"""The grip the passive fingers share, following the load the fingertips carry (beyond the
paper, whose grip is a constant).

The fingertips' force vectors (Observation.contact_force_n) sum to the force the hand puts
on the object: the grasp's internal forces cancel in that sum, and what is left carries the
object's weight and inertia. Its magnitude, filtered (`controller.load_filter_alpha`), is
the load L. The grip asks `controller.grip_per_load` x L, never less than
`controller.grip_force_n` nor more than `gait.load_grip_max_n` (at or below grip_force_n:
the paper's constant grip), and moves towards that at no more than `grip_rise_n_s` up and
`grip_fall_n_s` down. While the fixture holds the object the sum reads the weld, not the
load: the filter rests at zero and the grip at its base.

Why the sum and not each contact's tangential force against its normal force: in the default
50 g grasp at friction 1 the fore and ring fingers read t/f = 0.7-0.8 in the thumb's visit,
as high as those of a 190 g sphere at friction 0.76 that slides out; those ratios are the
grasp's locked-in internal forces, which scale with the grip. A constant 3 N grip holds
heavy objects that 2 N loses, and loses light ones (docs/results.md).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.controller import gait
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.params import ControlParams


class GripState(NamedTuple):
    grip_n: jax.Array  # () the passive fingers' mean planned force
    load_n: jax.Array  # (3,) filtered sum of the fingertips' forces on the object, palm frame


def init(params: ControlParams) -> GripState:
    g = jnp.asarray(params.controller.grip_force_n)
    return GripState(grip_n=g, load_n=jnp.zeros(3, g.dtype))


def step(s: GripState, obs: Observation, ph: gait.GaitPhase, params: ControlParams, dt_s: float) -> GripState:
    p = params.controller
    held = ph.phase == gait.FIXED
    a = p.load_filter_alpha
    load = jnp.where(held, 0.0, (1.0 - a) * s.load_n + a * obs.contact_force_n.sum(axis=0))
    base = p.grip_force_n
    ceiling = jnp.maximum(params.gait.load_grip_max_n, base)
    target = jnp.clip(p.grip_per_load * jnp.linalg.norm(load), base, ceiling)
    # between the last grip and a target inside [base, ceiling]: inside them too
    g = s.grip_n + jnp.clip(target - s.grip_n, -p.grip_fall_n_s * dt_s, p.grip_rise_n_s * dt_s)
    return GripState(grip_n=jnp.where(held, base, g), load_n=load)
