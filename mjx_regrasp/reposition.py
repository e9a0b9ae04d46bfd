"""RETURN, beyond the paper (gait.reposition): after MOVE the relaxed fingertip lifts off,
flies back to where it held the object at release and comes down to just above the surface.

Why: with the paper's gait the fingers ride round with the object, one rotation step per
visit and four per gait cycle, while Algorithm 1 slides the free tip only 1-2 mm per visit;
after 6-7 regrasps the fore and middle fingers reach the ends of their workspace and the
sphere drops (scripts/gait_drift.py). RETURN aims at the contact direction at release
(palm frame, about the tracked object centre) turned `gait.return_lead_steps` rotation
steps against the turn: with a lead of one step, the four steps the finger is then carried
until its next return take it from one step behind to three past its release direction.

The path knows nothing of the object's shape, only what the fingertip remembers and feels:
straight out by `gait.reposition_clearance_m` in the first quarter (slowly: a pressed tip
that jumps out releases its force in a cycle or two, a kick to the three-finger grasp,
measured 0.5 N and 0.0095 rad); across to the release direction (turned by the lead) at a
radius that never shrinks while it flies (the object has turned: its surface along that
direction may be farther out than at release); then, from RETURN_APPROACH_START of the
phase, in along the contact normal remembered at release (turned alike) at
RETURN_APPROACH_SPEED_M_S until the tactile sensor reports the touch, at most
`gait.return_approach_m` past the hover point RETURN_HOVER_M above the release distance
(bounded in time by the phase, in distance by that). The force loop takes the touch over
in EXPLORE, so the servo targets do not wind up against the object. The path is closed on
the commanded tip positions (FK of the servo targets), not the measured ones: integrating a
lagging finger's error into the targets overshoots and the tip lands hard (measured: 0.9 N,
not 0.1 N).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import gait
from .config import FINGERS, GaitConfig
from .spatial import clip_norm, quat_from_rotvec, quat_to_mat, unit

RETURN_HOVER_M = 1e-3  # the returning tip stops this far above its release distance
RETURN_LIFT_SPEED_M_S = 0.005  # speed limit while the returning tip lifts off
RETURN_LIFT_FRACTION = 0.25  # of RETURN: lifting off
RETURN_APPROACH_START = 0.6  # of RETURN: from here in along the remembered normal until the touch
RETURN_APPROACH_SPEED_M_S = 0.02
RETURN_GAIN = 0.3  # fraction of the remaining way commanded per cycle (then speed-limited)


class ReleaseMemory(NamedTuple):
    """Where each fingertip held the object at release (what RETURN goes back to)."""

    direction: jax.Array  # (4, 3) unit, tracked object centre -> fingertip centre, palm frame
    distance_m: jax.Array  # (4,)
    approach: jax.Array  # (4, 3) unit, the measured contact normal (tip centre -> contact), palm frame


def init() -> ReleaseMemory:
    n = len(FINGERS)
    return ReleaseMemory(direction=jnp.zeros((n, 3)), distance_m=jnp.zeros(n), approach=jnp.zeros((n, 3)))


def remember(mem: ReleaseMemory, fixed: jax.Array, centres: jax.Array, obj_pos: jax.Array,
             normals: jax.Array) -> ReleaseMemory:
    """While the fixture holds the object, keep the latest fingertip directions and the
    contact normals the tactile sensors measure (`normals`: tip centre -> contact)."""
    rel = centres - obj_pos
    return ReleaseMemory(direction=jnp.where(fixed, unit(rel), mem.direction),
                         distance_m=jnp.where(fixed, jnp.linalg.norm(rel, axis=-1), mem.distance_m),
                         approach=jnp.where(fixed, unit(normals), mem.approach))


def step(g: GaitConfig, sched: gait.Schedule, control_dt_s: float, ph: gait.GaitPhase, centres: jax.Array,
         obj_pos: jax.Array, obj_quat: jax.Array, mem: ReleaseMemory, touching: jax.Array) -> jax.Array:
    """This cycle's Cartesian step (4, 3), m, for every finger as if it were returning
    (`centres`: the commanded tip centres; `touching`: the tactile contact flags); the
    caller applies it to the active finger."""
    s = (ph.tau + 1.0) / sched.ret
    axis = quat_to_mat(obj_quat)[:, 0]
    lead = quat_to_mat(quat_from_rotvec(-g.return_lead_steps * sched.step_rad * axis))
    rel = centres - obj_pos
    radius = jnp.linalg.norm(rel, axis=-1)
    lifting = s < RETURN_LIFT_FRACTION
    approaching = s >= RETURN_APPROACH_START
    hover = mem.distance_m + RETURN_HOVER_M
    lift = g.reposition_clearance_m * gait.smooth(s / RETURN_LIFT_FRACTION)
    # out along the current direction while lifting (a sideways step would drag the tip over
    # the surface), then across at a radius that does not shrink
    fly_dir = jnp.where(lifting, unit(rel), mem.direction @ lead.T)
    fly_radius = jnp.where(lifting, hover + lift, jnp.maximum(radius, hover + g.reposition_clearance_m))
    fly = clip_norm(RETURN_GAIN * (obj_pos + fly_dir * fly_radius[:, None] - centres),
                    jnp.where(lifting, RETURN_LIFT_SPEED_M_S, g.reposition_speed_m_s) * control_dt_s)
    # in along the remembered normal until the touch, at most return_approach_m past the hover point
    room = radius - (hover - g.return_approach_m)
    go_in = ~touching & (room > 0)
    approach = (mem.approach @ lead.T) * (jnp.where(go_in, RETURN_APPROACH_SPEED_M_S * control_dt_s, 0.0))[:, None]
    return jnp.where(approaching, approach, fly)
