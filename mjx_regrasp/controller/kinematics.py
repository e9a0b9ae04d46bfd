"""The hand's own kinematic model, as a robot controller has it: no object, no mjx.Data.

Built once from the hand-only MJCF (`hand_model.from_mj_model`) and then pure JAX (this
module does not import mujoco):
fingertip forward kinematics from measured joint angles, contact-point position
Jacobians per finger (analytic: each hinge's axis x (point - anchor), from the same pass of
the forward kinematics), and a damped-least-squares IK step in actuator coordinates.

Fingers are padded to a common chain of `MAX_CHAIN` joints so that all four are
computed as one batched array (thumb: 5 joints; fingers: J4, J3, J2, J1 and one pad).
Everything is expressed in the palm frame, the paper's time-constant reference r.

Actuator coordinates z (one per actuator): thumb THJ5..THJ1, and per finger J4, J3 and
the tendon J0 = J1 + J2 with J1 = J2 = J0 / 2 (the E3M5 coupling). Joint angles are
q = E z, the Jacobian in actuator coordinates is J E.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config import FINGERS

MAX_CHAIN = 5
FINGER_JOINTS = {
    "th": ("THJ5", "THJ4", "THJ3", "THJ2", "THJ1"),
    "ff": ("FFJ4", "FFJ3", "FFJ2", "FFJ1"),
    "mf": ("MFJ4", "MFJ3", "MFJ2", "MFJ1"),
    "rf": ("RFJ4", "RFJ3", "RFJ2", "RFJ1"),
}
HAND_JOINTS = tuple(j for f in FINGERS for j in FINGER_JOINTS[f])  # 17, the measured vector
FINGER_ACTUATORS = {
    "th": ("A_THJ5", "A_THJ4", "A_THJ3", "A_THJ2", "A_THJ1"),
    "ff": ("A_FFJ4", "A_FFJ3", "A_FFJ0"),
    "mf": ("A_MFJ4", "A_MFJ3", "A_MFJ0"),
    "rf": ("A_RFJ4", "A_RFJ3", "A_RFJ0"),
}
HAND_ACTUATORS = tuple(a for f in FINGERS for a in FINGER_ACTUATORS[f])  # 14
PALM_BODY = "palm"


def _axis_angle_to_mat(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rodrigues; a zero axis (padding) gives the identity."""
    k = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class HandKinematics:
    """Serial chains of the four fingers, padded to MAX_CHAIN (arrays only: a pytree)."""

    body_pos: jax.Array  # (4, C, 3) body origin in its parent, m
    body_rot: jax.Array  # (4, C, 3, 3) body orientation in its parent
    joint_axis: jax.Array  # (4, C, 3) hinge axis in the body frame (0 for padding)
    joint_pos: jax.Array  # (4, C, 3) hinge anchor in the body frame, m
    joint_index: jax.Array  # (4, C) index into the 17 hand joints (17 = padding slot)
    tip_local: jax.Array  # (4, 3) fingertip sphere centre in the distal frame, m
    tip_radius_m: jax.Array  # (4,)
    joint_lower: jax.Array  # (17,) rad
    joint_upper: jax.Array  # (17,) rad
    coupling: jax.Array  # (17, 14) E: q = E z
    ctrl_lower: jax.Array  # (14,)
    ctrl_upper: jax.Array  # (14,)
    act_mask: jax.Array  # (4, 14) which actuators belong to each finger


def _per_slot(kin: HandKinematics, rows: jax.Array) -> jax.Array:
    """rows (17, ...) indexed by hand joint -> (4, C, ...) per chain slot, zero for padding."""
    return jnp.concatenate([rows, jnp.zeros((1, *rows.shape[1:]), rows.dtype)])[kin.joint_index]


def _chain_angles(kin: HandKinematics, q: jax.Array) -> jax.Array:
    return _per_slot(kin, q)  # (4, C)


def _chains(kin: HandKinematics, q: jax.Array):
    """Forward kinematics of the four chains: distal rotation (4, 3, 3) and origin (4, 3),
    and every hinge's axis and anchor (4, C, 3), all in the palm frame (the Jacobians'
    columns: a zero axis for padding)."""
    angles = _chain_angles(kin, q)

    def link(carry, x):
        r, t = carry
        p, rb, a, jp, th = x
        t = t + r @ p  # body origin, in the parent's frame
        r = r @ rb
        axis, anchor = r @ a, t + r @ jp  # the hinge in the palm frame (unmoved by its own angle)
        rj = _axis_angle_to_mat(a, th)
        t = t + r @ (jp - rj @ jp)  # hinge through its anchor jp (body frame)
        return (r @ rj, t), (axis, anchor)

    def one_finger(pos, rot, axis, jpos, ang):
        (r, t), (axes, anchors) = jax.lax.scan(link, (jnp.eye(3), jnp.zeros(3)), (pos, rot, axis, jpos, ang))
        return r, t, axes, anchors

    return jax.vmap(one_finger)(kin.body_pos, kin.body_rot, kin.joint_axis, kin.joint_pos, angles)


def distal_frames(kin: HandKinematics, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Rotation (4, 3, 3) and origin (4, 3) of each distal body in the palm frame."""
    r, t, _, _ = _chains(kin, q)
    return r, t


def tip_centres(kin: HandKinematics, q: jax.Array) -> jax.Array:
    """Fingertip sphere centres (4, 3), palm frame, m."""
    r, t = distal_frames(kin, q)
    return t + jnp.einsum("fij,fj->fi", r, kin.tip_local)


def contact_points(kin: HandKinematics, q: jax.Array, normals: jax.Array) -> jax.Array:
    """Contact points predicted from the joint angles: tip centre + radius * normal."""
    return tip_centres(kin, q) + kin.tip_radius_m[:, None] * normals


class HandState(NamedTuple):
    """The hand at one set of joint angles: computed once per control cycle and shared by
    the contact estimate, the grasp quality and the IK."""

    q: jax.Array  # (17,) joint angles, rad
    rot: jax.Array  # (4, 3, 3) distal body orientations, palm frame
    origin: jax.Array  # (4, 3) distal body origins, palm frame, m
    centres: jax.Array  # (4, 3) fingertip sphere centres, palm frame, m
    axes: jax.Array  # (4, C, 3) hinge axes, palm frame (zero: padding)
    anchors: jax.Array  # (4, C, 3) hinge anchors, palm frame, m


def hand_state(kin: HandKinematics, q: jax.Array) -> HandState:
    r, t, axes, anchors = _chains(kin, q)
    return HandState(q=q, rot=r, origin=t, centres=t + jnp.einsum("fij,fj->fi", r, kin.tip_local),
                     axes=axes, anchors=anchors)


def _chain_jacobians(hs: HandState, points: jax.Array) -> jax.Array:
    """d point / d angle (4, 3, C) per chain slot: axis x (point - anchor), the hinge's
    velocity field (analytic: forward-mode through the chains cost 17 passes of the FK)."""
    return jnp.swapaxes(jnp.cross(hs.axes, points[:, None, :] - hs.anchors), -1, -2)


def _point_jacobians(kin: HandKinematics, hs: HandState, points: jax.Array) -> jax.Array:
    slots = _per_slot(kin, jnp.eye(len(HAND_JOINTS), dtype=points.dtype))  # (4, C, 17)
    return jnp.einsum("fic,fcj->fij", _chain_jacobians(hs, points), slots)


def point_jacobians(kin: HandKinematics, q: jax.Array, points: jax.Array) -> jax.Array:
    """Position Jacobians (4, 3, 17) of points rigidly attached to each distal body.

    `points` (4, 3) are in the palm frame at joint angles q (e.g. the sensed contacts);
    each finger's block is non-zero only in that finger's joints.
    """
    return _point_jacobians(kin, hand_state(kin, q), points)


def jacobians_at(kin: HandKinematics, hs: HandState, points: jax.Array) -> jax.Array:
    """Jacobians (4, 3, 14) in actuator coordinates of `points` (4, 3) on the distal bodies
    at the state's joint angles, masked to each finger's actuators."""
    slots = _per_slot(kin, kin.coupling) * kin.act_mask[:, None, :]  # (4, C, 14): E's row of each chain slot
    return jnp.einsum("fic,fck->fik", _chain_jacobians(hs, points), slots)


def actuator_jacobians(kin: HandKinematics, q: jax.Array, points: jax.Array) -> jax.Array:
    """Jacobians (4, 3, 14) in actuator coordinates, masked to each finger's actuators."""
    return jacobians_at(kin, hand_state(kin, q), points)


def finger_jacobian(kin: HandKinematics, q: jax.Array, finger: str, point: jax.Array) -> jax.Array:
    """3 x n_f Jacobian of one finger's contact point wrt that finger's own joints."""
    i = FINGERS.index(finger)
    cols = np.array([HAND_JOINTS.index(j) for j in FINGER_JOINTS[finger]])
    pts = jnp.zeros((len(FINGERS), 3)).at[i].set(point)
    return point_jacobians(kin, q, pts)[i][:, cols]


def manipulability(jac: jax.Array) -> jax.Array:
    """det(J J^T) of a 3 x k Jacobian (batched over leading axes)."""
    return jnp.linalg.det(jac @ jnp.swapaxes(jac, -1, -2))


def dls_step(jac: jax.Array, dx: jax.Array, damping_m: float | jax.Array) -> jax.Array:
    """Damped least squares dz = J^T (J J^T + mu^2 I)^-1 dx, per finger, summed to (14,).

    jac (4, 3, 14) masked per finger (see actuator_jacobians), dx (4, 3) in m.
    """
    jjt = jac @ jnp.swapaxes(jac, -1, -2) + (damping_m**2) * jnp.eye(3)
    y = jnp.linalg.solve(jjt, dx[..., None])[..., 0]
    return jnp.einsum("fik,fi->k", jac, y)


LIMIT_TOL = 1e-6  # a servo target this close to its range's end counts as at the limit


def dls_step_within_limits(kin: HandKinematics, jac: jax.Array, dx: jax.Array, z: jax.Array,
                           damping_m: float | jax.Array, fingers: jax.Array) -> jax.Array:
    """dls_step for servo targets `z` that stay within their ranges: for the `fingers` (4,)
    bool, an actuator already at an end of its range that the step would drive
    further is taken out of the solve (its column zeroed), so the finger's other joints make
    the motion instead of the clip swallowing that actuator's share."""
    dz = dls_step(jac, dx, damping_m)
    blocked = ((z <= kin.ctrl_lower + LIMIT_TOL) & (dz < 0)) | ((z >= kin.ctrl_upper - LIMIT_TOL) & (dz > 0))
    return dls_step(jnp.where(blocked[None, None, :] & fingers[:, None, None], 0.0, jac), dx, damping_m)


def clip_ctrl(kin: HandKinematics, z: jax.Array) -> jax.Array:
    """Servo targets within the actuators' ranges (the joint limits)."""
    return jnp.clip(z, kin.ctrl_lower, kin.ctrl_upper)


def joints_from_ctrl(kin: HandKinematics, z: jax.Array) -> jax.Array:
    return kin.coupling @ z


def ctrl_from_joints(kin: HandKinematics, q: jax.Array) -> jax.Array:
    """Actuator coordinates of joint angles (least squares through the coupling)."""
    pinv = jnp.linalg.pinv(kin.coupling)
    return pinv @ q


def solve_tip_positions(
    kin: HandKinematics,
    targets: jax.Array,
    z0: jax.Array,
    iterations: int = 300,
    damping_m: float = 1e-3,
) -> jax.Array:
    """Actuator coordinates that put the tip centres at `targets` (4, 3), within limits."""

    def body(_, z):
        q = joints_from_ctrl(kin, z)
        centres = tip_centres(kin, q)
        jac = actuator_jacobians(kin, q, centres)
        return clip_ctrl(kin, z + 0.5 * dls_step(jac, targets - centres, damping_m))

    return jax.lax.fori_loop(0, iterations, body, clip_ctrl(kin, z0))
