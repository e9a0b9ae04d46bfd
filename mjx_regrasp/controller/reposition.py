"""RETURN, beyond the paper (gait.reposition): after MOVE the relaxed fingertip lifts off,
flies back to where it held the object at release and comes down to just above the surface.

Why: with the paper's gait the fingers ride round with the object, one rotation step per
visit and four per gait cycle, while Algorithm 1 slides the free tip only 1-2 mm per visit;
after 6-7 regrasps the fore and middle fingers reach the ends of their workspace and the
sphere drops (tools/limit_check.py shows the joints at their limits). RETURN aims at the contact direction at release
(palm frame, about the tracked object centre) turned `gait.return_lead_steps` rotation
steps against the turn: with a lead of one step, the four steps the finger is then carried
until its next return take it from one step behind to three past its release direction.

The path knows nothing of the object's shape, only what the fingertip remembers and feels:
straight out by `gait.reposition_clearance_m` in the first quarter (slowly: a pressed tip
that jumps out releases its force in a cycle or two, a kick to the three-finger grasp,
measured 0.5 N and 0.0095 rad), and at that speed for as long as the tactile sensor still
reports a touch (a tip pressed on by the object, e.g. pinned at a joint limit, slides off it
instead of jumping: measured in the 720 deg runs' first fore-finger RETURN, 0.0174 -> 0.0133
rad); across to the release direction (turned by the lead) at a
radius that never shrinks while it flies (the object has turned: its surface along that
direction may be farther out than at release); down in the last quarter towards
RETURN_HOVER_M above the release distance, stopping where the tactile sensor reports a
touch first (the command is then drawn back to the measured tip, so the servo targets do
not wind up against the object). The force loop makes the touch in EXPLORE. The path is
closed on the commanded tip positions (FK of the servo targets), not the measured ones:
integrating a lagging finger's error into the targets overshoots and the tip lands hard
(measured: 0.9 N, not 0.1 N).

Measured worse (8 episodes of 3 gait cycles, 5 cm sphere): coming in
along the remembered contact normal (or towards the centre) at 10-20 mm/s until the touch,
up to 6 mm past the hover point: 0/8 held, against 8/8 with the hover point (the tip lands
while EXPLORE starts, and the thumb's visit drops the object).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config import FINGERS, GaitConfig
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.spatial import clip_norm, quat_from_rotvec, quat_to_mat, unit

RETURN_HOVER_M = 1e-3  # the returning tip stops this far above its release distance
RETURN_LIFT_SPEED_M_S = 0.005  # speed limit while the returning tip lifts off
RETURN_LIFT_FRACTION = 0.25  # of RETURN: lifting off, and (mirrored) coming down
RETURN_GAIN = 0.3  # fraction of the remaining way commanded per cycle (then speed-limited)


class ReleaseMemory(NamedTuple):
    """Where each fingertip held the object at release (what RETURN goes back to)."""

    direction: jax.Array  # (4, 3) unit, tracked object centre -> fingertip centre, palm frame
    distance_m: jax.Array  # (4,)


def init() -> ReleaseMemory:
    return ReleaseMemory(direction=jnp.zeros((len(FINGERS), 3)), distance_m=jnp.zeros(len(FINGERS)))


def remember(mem: ReleaseMemory, fixed: jax.Array, centres: jax.Array, obj_pos: jax.Array) -> ReleaseMemory:
    """While the fixture holds the object, keep the latest fingertip directions."""
    rel = centres - obj_pos
    return ReleaseMemory(direction=jnp.where(fixed, unit(rel), mem.direction),
                         distance_m=jnp.where(fixed, jnp.linalg.norm(rel, axis=-1), mem.distance_m))


def step(g: GaitConfig, sched: gait.Schedule, control_dt_s: float, step_rad, ph: gait.GaitPhase, centres: jax.Array,
         obj_pos: jax.Array, obj_quat: jax.Array, mem: ReleaseMemory, touching: jax.Array,
         measured: jax.Array) -> jax.Array:
    """This cycle's Cartesian step (4, 3), m, for every finger as if it were returning
    (`centres`: the commanded tip centres, `measured`: the measured ones, both FK;
    `touching`: the tactile contact flags); the caller applies it to the active finger."""
    s = (ph.tau + 1.0) / sched.ret
    axis = quat_to_mat(obj_quat)[:, 0]
    lead = quat_to_mat(quat_from_rotvec(-g.return_lead_steps * step_rad * axis))
    rel = centres - obj_pos
    radius = jnp.linalg.norm(rel, axis=-1)
    lifting = s < RETURN_LIFT_FRACTION
    descending = s >= 1.0 - RETURN_LIFT_FRACTION
    lift = g.reposition_clearance_m * gait.smooth(jnp.minimum(s, 1.0 - s) / RETURN_LIFT_FRACTION)
    hover = mem.distance_m + RETURN_HOVER_M
    # out along the current direction while lifting (a sideways step would drag the tip over
    # the surface); across at a radius that does not shrink (the object has turned: its
    # surface there may be farther out than at release); down to the hover point
    direction = jnp.where(lifting, unit(rel), mem.direction @ lead.T)
    across = jnp.maximum(radius, hover + lift)
    target_radius = jnp.where(lifting | descending, hover + lift, across)
    target = obj_pos + direction * target_radius[:, None]
    vmax = jnp.where(lifting | (touching & ~descending), RETURN_LIFT_SPEED_M_S, g.reposition_speed_m_s) * control_dt_s
    dx = clip_norm(RETURN_GAIN * (target - centres), vmax[:, None])
    # a touch on the way down ends the descent there: the command comes back to where the tip
    # is (the servo lags its target; left ahead, it would press the tip in)
    return jnp.where((descending & touching)[:, None], RETURN_GAIN * (measured - centres), dx)
