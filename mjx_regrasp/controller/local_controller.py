"""Local manipulation controller (paper, section III-A/B): eq. 1 position part, PI force
part, one composite Cartesian correction per fingertip, damped-least-squares IK.

Inputs are an Observation and the controller's own state, never mjx.Data.

Robustness to the paper's 3 mm tactile noise is engineered, not assumed:
- contact estimate: the measured contact is expressed in the fingertip (distal) frame
  through the hand's own kinematics, projected onto the known fingertip sphere and
  averaged there (EMA, `contact_filter_alpha` per cycle). The contact moves slowly on the
  fingertip (rolling), while the fingertip's own motion comes exactly from the measured
  joint angles, so the palm-frame estimate is FK(q) o filtered local contact.
- force estimate: an EMA of the measured normal force (`force_filter_alpha`).
- eq. 1 uses the tracked object pose O (vision), so contact noise enters only through
  (R_delta - I)(p_i - o), small for small per-cycle motions.

Composite command, incremental in servo-target space (velocity-form PI):
    dx_i = kp_pos * dp_i + (kf_p * (e_i - e_i_prev) + kf_i * e_i) * d_i + dx_extra_i
    dz   = J^T (J J^T + mu^2 I)^-1 dx      (per finger, actuator coordinates; with RETURN,
                                           for the active finger in MOVE and RETURN an
                                           actuator at a limit that dz would pass is left out)
    z   <- clip(z + dz, joint limits)
with e_i = lambda_i - f_i the force error along the planned direction d_i.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.controller import kinematics as K
from mjx_regrasp.controller.force_planner import ForcePlan
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.params import ControllerParams
from mjx_regrasp.controller.spatial import clip_norm, quat_conj, quat_mul, quat_to_mat, unit


class ContactEstimate(NamedTuple):
    point_m: jax.Array  # (4, 3) palm frame
    normal: jax.Array  # (4, 3) tip centre -> contact, palm frame
    force_n: jax.Array  # (4,)
    in_contact: jax.Array  # (4,) bool (latest reading)


class ControllerState(NamedTuple):
    z: jax.Array  # (14,) servo targets, actuator coordinates
    local_dir: jax.Array  # (4, 3) filtered contact direction on each fingertip, distal frame
    force_n: jax.Array  # (4,) filtered normal force
    force_err_prev_n: jax.Array  # (4,)
    started: jax.Array  # () bool: filters initialised


def init(z0: jax.Array) -> ControllerState:
    return ControllerState(
        z=jnp.asarray(z0),
        local_dir=jnp.zeros((4, 3)).at[:, 2].set(1.0),
        force_n=jnp.zeros(4),
        force_err_prev_n=jnp.zeros(4),
        started=jnp.asarray(False),
    )


def estimate_contacts(
    kin: K.HandKinematics, p: ControllerParams, s: ControllerState, obs: Observation, hand: K.HandState
) -> tuple[ControllerState, ContactEstimate]:
    """Filter tactile readings in the fingertip frames; re-express them through FK(q)
    (`hand`: the hand at the measured joint angles)."""
    r, t = hand.rot, hand.origin
    local = jnp.einsum("fji,fj->fi", r, obs.contact_pos_m - t) - kin.tip_local
    measured_dir = unit(local)
    alpha = jnp.where(s.started, p.contact_filter_alpha, 1.0)
    upd = obs.in_contact[:, None]
    local_dir = jnp.where(upd, unit((1 - alpha) * s.local_dir + alpha * measured_dir), s.local_dir)
    beta = jnp.where(s.started, p.force_filter_alpha, 1.0)
    force = (1 - beta) * s.force_n + beta * obs.normal_force_n
    started = s.started | jnp.any(obs.in_contact)
    normal = jnp.einsum("fij,fj->fi", r, local_dir)
    point = t + jnp.einsum("fij,fj->fi", r, kin.tip_local) + kin.tip_radius_m[:, None] * normal
    s = s._replace(local_dir=local_dir, force_n=force, started=started)
    return s, ContactEstimate(point_m=point, normal=normal, force_n=force, in_contact=obs.in_contact)


def eq1_displacements(points: jax.Array, obj_pos, obj_quat, target_pos, target_quat) -> jax.Array:
    """dp_i = O' O^-1 p_i - p_i: contacts carried rigidly with the object's motion (eq. 1)."""
    r_delta = quat_to_mat(quat_mul(target_quat, quat_conj(obj_quat)))
    moved = (points - obj_pos) @ r_delta.T + target_pos
    return moved - points


def command(
    kin: K.HandKinematics,
    p: ControllerParams,
    s: ControllerState,
    hand: K.HandState,
    est: ContactEstimate,
    fplan: ForcePlan,
    dp: jax.Array,
    dx_extra: jax.Array,
    force_on: jax.Array,
    limit_aware: jax.Array | None = None,
) -> ControllerState:
    """Composite position/force correction -> IK (at the estimated contacts) -> new servo
    targets. `force_on` (4,) switches a finger's force loop off (a finger in free flight
    has no force to track); `limit_aware` (4,): fingers for which an actuator at a limit is
    left out of the IK (Controller.limit_aware says which, and the measurements why; None:
    none, the plain step)."""
    err = fplan.magnitude_n - est.force_n
    force_term = (p.kf_p * (err - s.force_err_prev_n) + p.kf_i * err)[:, None] * fplan.direction
    force_term = jnp.where(force_on[:, None], force_term, 0.0)
    dx = p.kp_pos * dp + force_term + dx_extra
    dx = clip_norm(dx, p.max_step_m)
    jac = K.jacobians_at(kin, hand, est.point_m)
    dz = (K.dls_step(jac, dx, p.ik_damping_m) if limit_aware is None else
          K.dls_step_within_limits(kin, jac, dx, s.z, p.ik_damping_m, limit_aware))
    z = K.clip_ctrl(kin, s.z + dz)
    return s._replace(z=z, force_err_prev_n=err)
