"""A full episode, cycle by cycle: sensors -> controller -> (a backend's physics) -> score, log.

Each cycle reads the physics state only to observe (sensors, with noise from an explicit key)
and to score (ground truth for the metrics); the controller sees Observations alone.
Keys: episode key = fold_in(PRNGKey(seed), episode index), split into a sensing and an
exploration key; cycle t's sensor noise uses fold_in(sensing key, t), visit v's random
initial gradient fold_in(exploration key, v). Results therefore do not depend on batch or
chunk size.

The metrics, each declared once, and what the pose error means: `scoring.py`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config import Config
from mjx_regrasp.controller import estimation, gait
from mjx_regrasp.controller.core import X_AXIS, ControlInfo, Controller, ControllerCarry
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.spatial import quat_conj, quat_from_rotvec, quat_mul, quat_to_mat, quat_to_rotvec
from mjx_regrasp.controller.spec import ControllerSpec
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world import scoring
from mjx_regrasp.world import sensors as sensors_mod
from mjx_regrasp.world.params import Params
from mjx_regrasp.world.scene import Scene
from mjx_regrasp.world.sensors import SensorState, observe, true_contacts

INIT_STREAM = 0x1A17  # fold_in tag of the sensing key for the reading that starts the controller


def episode_key(seed, episode) -> jax.Array:
    return jax.random.fold_in(jax.random.PRNGKey(seed), episode)


class EpisodeState(NamedTuple):
    data: object  # mjx.Data
    ctrl: ControllerCarry
    sensors: SensorState
    score: scoring.Score
    t: jax.Array
    key: jax.Array  # sensing key
    explore_key: jax.Array


class Decision(NamedTuple):
    """One cycle's sensing and control, before the physics runs."""

    ctrl: ControllerCarry
    info: ControlInfo
    obs: Observation
    sensors: SensorState


class LogRow(NamedTuple):
    """One logged cycle (decimated by episode.log_every)."""

    t: jax.Array
    phase: jax.Array
    active: jax.Array
    planned_force_n: jax.Array  # (4,)
    measured_force_n: jax.Array  # (4,) noisy reading
    true_force_n: jax.Array  # (4,)
    true_tangential_n: jax.Array  # (4,) magnitude of the true tangential contact force
    object_pos_m: jax.Array  # (3,) true, palm frame
    object_quat: jax.Array  # (4,) true, palm frame
    believed_pos_m: jax.Array  # (3,) the pose the controller used (the estimator's belief, or vision without it)
    believed_quat: jax.Array  # (4,)
    vision_pos_m: jax.Array  # (3,) the latest delivered vision frame (noisy, late, biased)
    vision_quat: jax.Array  # (4,)
    vision_fresh: jax.Array  # () a new frame arrived this cycle
    target_pos_m: jax.Array  # (3,)
    rotation_rad: jax.Array  # true rotation about the object's x axis since the start
    target_rotation_rad: jax.Array
    phi_m: jax.Array  # (4,)
    phi_s: jax.Array
    sigma_min: jax.Array
    phi: jax.Array
    contact_obj_m: jax.Array  # (4, 3) true contacts in the object frame (the point cloud)
    in_contact: jax.Array  # (4,) true
    position_error_m: jax.Array  # true object position vs target (true release pose + commanded motion)
    orientation_error_rad: jax.Array  # angle of q_target^-1 q
    estimate_pos_error_m: jax.Array  # true vs believed object position
    estimate_rot_error_rad: jax.Array
    vision_pos_error_m: jax.Array  # true vs the latest vision frame (what the estimate improves on)
    vision_rot_error_rad: jax.Array
    stability_branch: jax.Array  # the objective followed phi_s
    odom_scale: jax.Array  # (3,) the estimator's creep factors k, per palm axis
    odom_rotvec_rad: jax.Array  # (3,) the grasp's rotation in this cycle, palm frame
    target_quat: jax.Array  # (4,) true target orientation (true release pose turned as commanded), palm frame
    qpos: jax.Array  # (nq,) the physics state with episode.log_qpos, else (0,)


def controller_spec(cfg: Config) -> ControllerSpec:
    """What the controller is told of an experiment: its own sections, the control period and
    the cycles whose decisions are logged (the vision latency it assumes is traced: Params.control).
    Nothing of the object, the grasp or the world's noise."""
    return ControllerSpec(controller=cfg.controller, explore=cfg.explore, estimator=cfg.estimator, gait=cfg.gait,
                          control_dt_s=cfg.sim.control_dt_s, log_every=cfg.episode.log_every)


def rotation_about_x(q0, q):
    """Signed rotation (rad) about the object's own x axis from q0 to q (in (-pi, pi]:
    sum it over small steps to unwrap)."""
    rv = quat_to_rotvec(quat_mul(quat_conj(q0), q))
    return rv[0]


class Episode:
    """One episode as init, then per cycle `control` (sensors and controller: the servo
    targets) and, once a backend has stepped the physics to them, `finish` (score and log
    the new state). The backends (backends/) run the physics between the two: MJX inside one
    lax.scan, C MuJoCo on host threads."""

    def __init__(self, scene: Scene, cfg: Config | None = None):
        self.scene = scene
        self.cfg = scene.cfg if cfg is None else cfg
        self.controller = Controller(controller_spec(self.cfg), scene.kin)
        self.schedule = self.controller.schedule
        self.log_every = self.cfg.episode.log_every
        self.n_logs = -(-self.schedule.total // self.log_every)
        self.n_cycles = self.n_logs * self.log_every  # padded: the tail holds the final pose

    def init(self, d0, episode, params: Params, ctrl0: jax.Array | None = None) -> EpisodeState:
        """`ctrl0` (14,) overrides the scene's initial servo targets (a batched model's own grasp)."""
        key, explore_key = jax.random.split(episode_key(params.episode.seed, episode))
        sens = sensors_mod.init(self.scene, d0, key, params.noise)
        _, obs = observe(self.scene, sens, d0, jax.random.fold_in(key, INIT_STREAM), params.noise, jnp.asarray(0))
        p0, q0 = scene_mod.object_pose_palm(self.scene, d0)
        score = scoring.init(self.schedule.visits, p0, q0)
        z0 = jnp.asarray(self.scene.ctrl0 if ctrl0 is None else ctrl0)
        return EpisodeState(data=d0, ctrl=self.controller.init(z0, obs, params.control), sensors=sens, score=score,
                            t=jnp.asarray(0), key=key, explore_key=explore_key)

    def control(self, s: EpisodeState, params: Params) -> tuple[Decision, jax.Array]:
        """Sensors and controller: (this cycle's Decision, servo targets).

        `params` (params.Params: gains, Algorithm 1 settings, noise, estimator) are traced
        arrays: sweeps vmap them."""
        sens, obs = observe(self.scene, s.sensors, s.data, jax.random.fold_in(s.key, s.t), params.noise, s.t)
        t_ctrl = jnp.minimum(s.t, self.schedule.total - 1)
        ctrl, z, info = self.controller.step(s.ctrl, obs, t_ctrl, s.explore_key, params.control)
        return Decision(ctrl=ctrl, info=info, obs=obs, sensors=sens), z

    def finish(self, s: EpisodeState, d, dec: Decision):
        """Score the new physics state `d` and log it (ground truth, never seen by the controller)."""
        truth = self._truth(s, d, dec.info, dec.obs)  # once per cycle, shared by scoring and logging
        cycle = scoring.cycle(s.score, s.t, d.qpos, dec.info, truth, self.schedule, self.cfg.episode)
        score = scoring.update(s.score, cycle, s.t < self.schedule.fixed)
        row = self._log_row(s, dec.obs, dec.info, truth, d)
        return s._replace(data=d, ctrl=dec.ctrl, sensors=dec.sensors, score=score, t=s.t + 1), row

    def _truth(self, s: EpisodeState, d, info: ControlInfo, obs: Observation) -> scoring.Truth:
        pos, quat = scene_mod.object_pose_palm(self.scene, d)
        c = true_contacts(self.scene, d)
        welded = s.t < self.schedule.fixed  # this cycle's physics ran with the weld on
        ref_pos = jnp.where(welded, pos, s.score.release_pos_m)
        ref_quat = jnp.where(welded, quat, s.score.release_quat)
        target_quat = quat_mul(ref_quat, quat_from_rotvec(jnp.array(X_AXIS) * info.phase.rotation_rad))
        # the state this cycle's readings came from (before its physics): the estimate is of
        # it, and the turn since it is this cycle's step of the unwrapped rotation
        pos_seen, quat_seen = scene_mod.object_pose_palm(self.scene, s.data)
        est_pos_err, est_rot_err = estimation.pose_error(pos_seen, quat_seen, info.object_pos_m, info.object_quat)
        vis_pos_err, vis_rot_err = estimation.pose_error(pos_seen, quat_seen, obs.object_pos_m, obs.object_quat)
        return scoring.Truth(
            pos=pos, quat=quat, found=c.found, force=c.force_n,
            tangential=jnp.linalg.norm(c.tangential_n, axis=-1), contact=c.pos_m,
            pos_err=jnp.linalg.norm(pos - ref_pos),
            ori_err=jnp.linalg.norm(quat_to_rotvec(quat_mul(quat_conj(target_quat), quat))),
            rotation_step=rotation_about_x(quat_seen, quat), target_pos=ref_pos, target_quat=target_quat,
            est_pos_err=est_pos_err, est_rot_err=est_rot_err, vision_pos_err=vis_pos_err, vision_rot_err=vis_rot_err,
        )

    def _log_row(self, s: EpisodeState, obs: Observation, info: ControlInfo, tr: scoring.Truth, d) -> LogRow:
        contact_obj = (tr.contact - tr.pos) @ quat_to_mat(tr.quat)  # object frame: R^T (p - o)
        return LogRow(
            t=s.t, phase=info.phase.phase, active=info.phase.active, planned_force_n=info.planned_force_n,
            measured_force_n=obs.normal_force_n, true_force_n=tr.force, true_tangential_n=tr.tangential,
            object_pos_m=tr.pos, object_quat=tr.quat,
            believed_pos_m=info.object_pos_m, believed_quat=info.object_quat, vision_pos_m=obs.object_pos_m,
            vision_quat=obs.object_quat, vision_fresh=obs.vision_fresh,
            target_pos_m=tr.target_pos, rotation_rad=s.score.acc["rotation_achieved_rad"] + tr.rotation_step,
            target_rotation_rad=info.phase.rotation_rad, phi_m=info.phi_m, phi_s=info.phi_s,
            sigma_min=info.sigma_min, phi=info.phi, contact_obj_m=contact_obj, in_contact=tr.found,
            position_error_m=tr.pos_err, orientation_error_rad=tr.ori_err, estimate_pos_error_m=tr.est_pos_err,
            estimate_rot_error_rad=tr.est_rot_err, vision_pos_error_m=tr.vision_pos_err,
            vision_rot_error_rad=tr.vision_rot_err, stability_branch=info.stability_branch,
            odom_scale=info.odom_scale, odom_rotvec_rad=info.odom_rotvec_rad, target_quat=tr.target_quat,
            qpos=d.qpos if self.cfg.episode.log_qpos else jnp.zeros(0, d.qpos.dtype),
        )


def metrics(final: EpisodeState | scoring.Score, cfg: Config) -> dict[str, np.ndarray]:
    """Per-episode metrics as numpy arrays (leading axis: episodes), from a final state or
    its score (scoring.METRICS)."""
    score = final.score if isinstance(final, EpisodeState) else final
    return scoring.report(score, cfg.episode, gait.schedule(controller_spec(cfg)).visits)
