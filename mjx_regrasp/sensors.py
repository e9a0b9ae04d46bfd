"""What real sensors give, as one pure function of (mjx.Data, key) -> Observation.

Per fingertip (FINGERS order T, F, M, R): a contact flag, the contact position in the
palm frame (tactile array), the contact normal from the known fingertip geometry
(tip centre -> contact point) and the scalar normal-force magnitude; the object pose
(visual tracking); the joint angles (encoders). Gaussian noise from an explicit key.

Conventions: with no contact a finger reports zeros (position, normal, force) and
in_contact False. Force noise is added without clipping (a noisy reading may dip below
zero, as a real sensor's does), so its mean and sigma stay as configured.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .observation import Observation
from .params import NoiseParams
from .scene import Scene, object_pose_palm
from .spatial import quat_from_rotvec, quat_mul, unit


def true_contacts(scene: Scene, d) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Noise-free (found, normal force, contact position in palm frame, tip centres)."""
    idx = scene.index
    adr = jnp.asarray(idx.touch_adr)[:, None] + jnp.arange(10)[None]
    raw = d.sensordata[adr]  # (4, 10): found, force(3, contact frame), pos(3), normal(3)
    found = raw[:, 0] > 0
    force = jnp.abs(raw[:, 1])
    rot = jnp.asarray(idx.palm_rot.T)
    palm = jnp.asarray(idx.palm_pos)
    pos = (raw[:, 4:7] - palm) @ rot.T
    centres = (d.site_xpos[jnp.asarray(idx.tip_sites)] - palm) @ rot.T
    return found, force, pos, centres


def observe(scene: Scene, d, key: jax.Array, noise: NoiseParams) -> Observation:
    """The readings of one physics state; `noise` (params.NoiseParams) are traced arrays."""
    found, force, pos, centres = true_contacts(scene, d)
    in_contact = found & (force > noise.touch_threshold_n)
    k_pos, k_force, k_opos, k_orot, k_joint = jax.random.split(key, 5)
    pos = pos + noise.contact_pos_std_m * jax.random.normal(k_pos, pos.shape)
    force = force + noise.force_std_n * jax.random.normal(k_force, force.shape)
    radial = pos - centres
    normal = unit(radial)
    mask = in_contact[:, None]
    obj_pos, obj_quat = object_pose_palm(scene, d)
    obj_pos = obj_pos + noise.object_pos_std_m * jax.random.normal(k_opos, (3,))
    obj_quat = quat_mul(obj_quat, quat_from_rotvec(noise.object_rot_std_rad * jax.random.normal(k_orot, (3,))))
    q = d.qpos[jnp.asarray(scene.index.hand_qpos)]
    q = q + noise.joint_angle_std_rad * jax.random.normal(k_joint, q.shape)
    return Observation(
        in_contact=in_contact,
        contact_pos_m=jnp.where(mask, pos, 0.0),
        contact_normal=jnp.where(mask, normal, 0.0),
        normal_force_n=jnp.where(in_contact, force, 0.0),
        object_pos_m=obj_pos,
        object_quat=obj_quat,
        joint_pos_rad=q,
    )
