"""What real sensors give: a pure init/step pair over (mjx.Data, key) -> Observation.

Per fingertip (FINGERS order T, F, M, R): a contact flag, the contact position in the
palm frame (tactile array), the contact normal from the known fingertip geometry
(tip centre -> contact point), the normal-force magnitude and the whole force vector (a
three-axis fingertip force sensor); the object pose (visual tracking); the joint angles
(encoders).

The error model (config `noise.*`, every number traced):
- white Gaussian noise on every reading, from the cycle's key;
- constant calibration biases drawn once per episode from the episode key (`init`):
  a vision position offset and a body-frame orientation offset of the configured magnitudes
  in random directions, an offset of +-`joint_angle_bias_rad` on every encoder, and a
  tactile position offset per fingertip, fixed in the fingertip's frame;
- vision at `vision_rate_hz` (a frame is captured in cycle t when t * dt * rate crosses an
  integer) delivered `vision_latency_cycles` cycles after its capture; between deliveries
  the Observation repeats the last frame with `vision_fresh` False;
- contact presence from the MEASURED force: the force reading (the true normal force, zero
  without contact, plus noise, never clipped, so its mean and sigma stay as configured) is
  reported every cycle, and a contact is reported where that reading exceeds
  `touch_threshold_n`. Tactile position and normal are reported (else zeros) only then; a
  false positive's position is the fingertip centre plus noise, as a pad touched by nothing
  reports noise;
- the force vector (every cycle, palm frame): the normal reading above along the contact
  normal, and the true tangential force with `force_std_n` noise on each of the contact
  frame's tangent axes (without contact, the fingertip's own axes), the tangential noise drawn
  from a stream of its own so that every other reading keeps its draws.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config import MAX_VISION_LATENCY_CYCLES
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.spatial import quat_from_rotvec, quat_mul, unit
from mjx_regrasp.world.params import NoiseParams
from mjx_regrasp.world.scene import Scene, object_pose_palm

CALIBRATION_STREAM = 0x5EED  # fold_in tag of the episode key for the biases (not a cycle index)
TANGENTIAL_STREAM = 0x7A46  # fold_in tag of the cycle key for the tangential force's noise


class Calibration(NamedTuple):
    """One episode's constant sensor offsets."""

    object_pos_m: jax.Array  # (3,) palm frame
    object_rotvec_rad: jax.Array  # (3,) body frame
    joint_rad: jax.Array  # (17,)
    contact_local_m: jax.Array  # (4, 3) fingertip (site) frame


class SensorState(NamedTuple):
    calibration: Calibration
    frames_pos_m: jax.Array  # (L+1, 3) captured vision positions, newest first
    frames_quat: jax.Array  # (L+1, 4)
    frames_new: jax.Array  # (L+1,) bool: a frame was captured in that cycle
    held_pos_m: jax.Array  # (3,) the last delivered frame
    held_quat: jax.Array  # (4,)


class Contacts(NamedTuple):
    """Noise-free contact state of the four fingertips (palm frame)."""

    found: jax.Array  # (4,) bool
    force_n: jax.Array  # (4,) normal force
    tangential_n: jax.Array  # (4, 2) tangential force on the contact frame's two tangent axes
    frame: jax.Array  # (4, 3, 3) the contact frame's rows (normal tip -> object, tangent, their cross), palm frame
    pos_m: jax.Array  # (4, 3) contact position
    centres_m: jax.Array  # (4, 3) fingertip sphere centres


def force_vector(normal_n: jax.Array, tangential_n: jax.Array, frame: jax.Array) -> jax.Array:
    """(4, 3) force vectors from their normal (4,) and tangential (4, 2) components in the
    contact frames (4, 3, 3)."""
    return jnp.einsum("fk,fki->fi", jnp.concatenate([normal_n[:, None], tangential_n], axis=1), frame)


def true_contacts(scene: Scene, d) -> Contacts:
    idx = scene.index
    adr = jnp.asarray(idx.touch_adr)[:, None] + jnp.arange(13)[None]
    raw = d.sensordata[adr]  # (4, 13): found, force(3, contact frame), pos(3), normal(3), tangent(3)
    found = raw[:, 0] > 0
    rot = jnp.asarray(idx.palm_rot.T)
    palm = jnp.asarray(idx.palm_pos)
    normal, tangent = raw[:, 7:10] @ rot.T, raw[:, 10:13] @ rot.T
    frame = jnp.stack([normal, tangent, jnp.cross(normal, tangent)], axis=1)
    return Contacts(found=found, force_n=jnp.where(found, jnp.abs(raw[:, 1]), 0.0),
                    tangential_n=jnp.where(found[:, None], raw[:, 2:4], 0.0), frame=frame,
                    pos_m=(raw[:, 4:7] - palm) @ rot.T,
                    centres_m=(d.site_xpos[jnp.asarray(idx.tip_sites)] - palm) @ rot.T)


def _random_unit(key: jax.Array, shape) -> jax.Array:
    return unit(jax.random.normal(key, (*shape, 3)))


def calibration(key: jax.Array, noise: NoiseParams, n_joints: int) -> Calibration:
    """The episode's biases from its key (magnitudes from `noise`, directions and signs drawn)."""
    k_pos, k_rot, k_joint, k_tact = jax.random.split(jax.random.fold_in(key, CALIBRATION_STREAM), 4)
    sign = jnp.where(jax.random.bernoulli(k_joint, 0.5, (n_joints,)), 1.0, -1.0)
    return Calibration(object_pos_m=noise.object_pos_bias_m * _random_unit(k_pos, ()),
                       object_rotvec_rad=noise.object_rot_bias_rad * _random_unit(k_rot, ()),
                       joint_rad=noise.joint_angle_bias_rad * sign,
                       contact_local_m=noise.contact_pos_bias_m * _random_unit(k_tact, (4,)))


def _vision_frame(scene: Scene, d, cal: Calibration, key: jax.Array, noise: NoiseParams):
    k_pos, k_rot = jax.random.split(key)
    pos, quat = object_pose_palm(scene, d)
    pos = pos + cal.object_pos_m + noise.object_pos_std_m * jax.random.normal(k_pos, (3,))
    quat = quat_mul(quat, quat_from_rotvec(cal.object_rotvec_rad))
    quat = quat_mul(quat, quat_from_rotvec(noise.object_rot_std_rad * jax.random.normal(k_rot, (3,))))
    return pos, quat


def captures_frame(t: jax.Array, rate_hz, control_dt_s: float) -> jax.Array:
    """Whether the camera captures in cycle t (cycle 0 always)."""
    n = lambda k: jnp.floor(k * control_dt_s * rate_hz + 1e-6)  # noqa: E731
    return (t == 0) | (n(t) > n(t - 1)) | (rate_hz * control_dt_s >= 1.0)


def init(scene: Scene, d, key: jax.Array, noise: NoiseParams) -> SensorState:
    """The episode's calibration and a vision buffer filled with the first frame (the object
    is welded then, so every frame before delivery shows the same pose)."""
    cal = calibration(key, noise, len(scene.index.hand_qpos))
    n = MAX_VISION_LATENCY_CYCLES + 1
    pos, quat = _vision_frame(scene, d, cal, jax.random.fold_in(key, CALIBRATION_STREAM + 1), noise)
    return SensorState(calibration=cal, frames_pos_m=jnp.tile(pos, (n, 1)), frames_quat=jnp.tile(quat, (n, 1)),
                       frames_new=jnp.zeros(n, bool), held_pos_m=pos, held_quat=quat)


def observe(scene: Scene, s: SensorState, d, key: jax.Array, noise: NoiseParams,
            t: jax.Array) -> tuple[SensorState, Observation]:
    """The readings of one physics state in cycle t; `noise` (params.NoiseParams) are traced arrays."""
    cal = s.calibration
    c = true_contacts(scene, d)
    found, force, pos, centres = c.found, c.force_n, c.pos_m, c.centres_m
    k_pos, k_force, k_vision, k_joint = jax.random.split(key, 4)
    idx = scene.index
    tip_rot = jnp.asarray(idx.palm_rot.T) @ d.site_xmat[jnp.asarray(idx.tip_sites)].reshape(-1, 3, 3)  # palm<-tip
    pos = jnp.where(found[:, None], pos, centres) + jnp.einsum("fij,fj->fi", tip_rot, cal.contact_local_m)
    pos = pos + noise.contact_pos_std_m * jax.random.normal(k_pos, pos.shape)
    force = force + noise.force_std_n * jax.random.normal(k_force, force.shape)
    tangential = c.tangential_n + noise.force_std_n * jax.random.normal(jax.random.fold_in(key, TANGENTIAL_STREAM),
                                                                        c.tangential_n.shape)
    frame = jnp.where(found[:, None, None], c.frame, jnp.swapaxes(tip_rot, 1, 2)[:, [2, 0, 1]])
    force_vec = force_vector(force, tangential, frame)
    in_contact = force > noise.touch_threshold_n
    normal = unit(pos - centres)
    mask = in_contact[:, None]
    # vision: capture now, deliver the frame captured L cycles ago
    cpos, cquat = _vision_frame(scene, d, cal, k_vision, noise)
    new = captures_frame(t, noise.vision_rate_hz, scene.cfg.sim.control_dt_s)
    frames_pos = jnp.concatenate([cpos[None], s.frames_pos_m[:-1]])
    frames_quat = jnp.concatenate([cquat[None], s.frames_quat[:-1]])
    frames_new = jnp.concatenate([new[None], s.frames_new[:-1]])
    late = noise.vision_latency_cycles
    fresh = frames_new[late]
    held_pos = jnp.where(fresh, frames_pos[late], s.held_pos_m)
    held_quat = jnp.where(fresh, frames_quat[late], s.held_quat)
    q = d.qpos[jnp.asarray(idx.hand_qpos)] + cal.joint_rad
    q = q + noise.joint_angle_std_rad * jax.random.normal(k_joint, q.shape)
    obs = Observation(
        in_contact=in_contact,
        contact_pos_m=jnp.where(mask, pos, 0.0),
        contact_normal=jnp.where(mask, normal, 0.0),
        normal_force_n=force,
        contact_force_n=force_vec,
        object_pos_m=held_pos,
        object_quat=held_quat,
        vision_fresh=fresh,
        joint_pos_rad=q,
    )
    state = SensorState(calibration=cal, frames_pos_m=frames_pos, frames_quat=frames_quat, frames_new=frames_new,
                        held_pos_m=held_pos, held_quat=held_quat)
    return state, obs


def read(scene: Scene, d, key: jax.Array, noise: NoiseParams) -> Observation:
    """One reading of a state with a fresh sensor state (calibration drawn from `key`, the
    frame captured and delivered now): for looking at a single state, tests and notebooks."""
    return observe(scene, init(scene, d, key, noise), d, key, noise, jnp.asarray(0))[1]
