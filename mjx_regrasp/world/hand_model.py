"""The hand's MJCF read into `kinematics.HandKinematics` (C MuJoCo, on the host, once).

The controller's own model of the hand, as a robot has it: chains, joint limits, the
tendon coupling and the fingertip spheres. The object is never read.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_regrasp.config import FINGERS
from mjx_regrasp.controller.kinematics import (
    FINGER_ACTUATORS,
    FINGER_JOINTS,
    HAND_ACTUATORS,
    HAND_JOINTS,
    MAX_CHAIN,
    PALM_BODY,
    HandKinematics,
)


def from_mj_model(m: mujoco.MjModel) -> HandKinematics:
    """Extract the chains from a compiled model of the hand (the object is not read)."""
    palm = m.body(PALM_BODY).id
    nf, c = len(FINGERS), MAX_CHAIN
    body_pos = np.zeros((nf, c, 3))
    body_rot = np.tile(np.eye(3), (nf, c, 1, 1))
    joint_axis = np.zeros((nf, c, 3))
    joint_pos = np.zeros((nf, c, 3))
    joint_index = np.full((nf, c), len(HAND_JOINTS), dtype=np.int32)
    tip_local = np.zeros((nf, 3))
    tip_radius = np.zeros(nf)
    for i, f in enumerate(FINGERS):
        chain = []
        b = m.site(f"{f}_tip_centre").bodyid[0]
        while b != palm:
            if b == 0:
                raise ValueError(f"finger {f} is not attached to the palm body")
            chain.append(b)
            b = m.body_parentid[b]
        chain.reverse()
        if len(chain) != len(FINGER_JOINTS[f]):
            raise ValueError(f"finger {f}: expected {len(FINGER_JOINTS[f])} bodies, found {len(chain)}")
        for k, (body, jname) in enumerate(zip(chain, FINGER_JOINTS[f])):
            j = m.joint(jname)
            if j.bodyid[0] != body or m.body_jntnum[body] != 1 or j.type[0] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"joint {jname} must be the only hinge of its body")
            body_pos[i, k] = m.body_pos[body]
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, m.body_quat[body])
            body_rot[i, k] = mat.reshape(3, 3)
            joint_axis[i, k] = m.jnt_axis[j.id]
            joint_pos[i, k] = m.jnt_pos[j.id]
            joint_index[i, k] = HAND_JOINTS.index(jname)
        site = m.site(f"{f}_tip_centre")
        tip_local[i] = site.pos
        tip_radius[i] = m.geom_size[m.geom(f"{f}_tip").id, 0]
    lower = np.array([m.joint(j).range[0] for j in HAND_JOINTS])
    upper = np.array([m.joint(j).range[1] for j in HAND_JOINTS])
    coupling = np.zeros((len(HAND_JOINTS), len(HAND_ACTUATORS)))
    act_mask = np.zeros((nf, len(HAND_ACTUATORS)), dtype=bool)
    for f_i, f in enumerate(FINGERS):
        for a in FINGER_ACTUATORS[f]:
            ai = HAND_ACTUATORS.index(a)
            act_mask[f_i, ai] = True
            if a.endswith("J0"):  # tendon J1 + J2, J1 = J2
                for jn in (a[2:4] + "J1", a[2:4] + "J2"):
                    coupling[HAND_JOINTS.index(jn), ai] = 0.5
            else:
                coupling[HAND_JOINTS.index(a[2:]), ai] = 1.0
    ctrl_lower = np.array([m.actuator(a).ctrlrange[0] for a in HAND_ACTUATORS])
    ctrl_upper = np.array([m.actuator(a).ctrlrange[1] for a in HAND_ACTUATORS])
    as_j = lambda x: jnp.asarray(x)  # noqa: E731
    return HandKinematics(
        body_pos=as_j(body_pos), body_rot=as_j(body_rot), joint_axis=as_j(joint_axis),
        joint_pos=as_j(joint_pos), joint_index=jnp.asarray(joint_index), tip_local=as_j(tip_local),
        tip_radius_m=as_j(tip_radius), joint_lower=as_j(lower), joint_upper=as_j(upper),
        coupling=as_j(coupling), ctrl_lower=as_j(ctrl_lower), ctrl_upper=as_j(ctrl_upper),
        act_mask=jnp.asarray(act_mask),
    )


def hand_joint_qpos_adr(m: mujoco.MjModel, names: Sequence[str] = HAND_JOINTS) -> np.ndarray:
    return np.array([m.joint(j).qposadr[0] for j in names])


def hand_actuator_ids(m: mujoco.MjModel, names: Sequence[str] = HAND_ACTUATORS) -> np.ndarray:
    return np.array([m.actuator(a).id for a in names])
