"""The whole regrasp controller as one pure init/step pair over Observations.

Per control cycle: gait phase -> contact estimate -> force plan (blended between the
four- and three-finger plans while a finger relaxes or regrips) -> eq. 1 displacements
toward the target pose -> grasp quality -> Algorithm 1 for the active finger during
EXPLORE -> composite position/force command -> DLS IK -> servo targets.

It never receives mjx.Data or anything about the object but its tracked pose.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import exploration, gait, grasp_quality, local_controller
from . import kinematics as K
from .config import FINGERS, Config
from .force_planner import ForcePlan, plan
from .local_controller import ControllerParams
from .sensors import Observation
from .spatial import clip_norm, quat_from_rotvec, quat_mul, quat_to_mat, unit

RETURN_HOVER_M = 1e-3  # the returning tip stops this far above its release distance
RETURN_LIFT_SPEED_M_S = 0.005  # speed limit while the returning tip lifts off
RETURN_LIFT_FRACTION = 0.25  # of RETURN: lifting off, and (mirrored) coming down
RETURN_GAIN = 0.3  # fraction of the remaining way commanded per cycle (then speed-limited)


class ControllerCarry(NamedTuple):
    local: local_controller.ControllerState
    explore: exploration.ExploreState
    ref_pos_m: jax.Array  # (3,) tracked object pose at release: "rotate in place"
    ref_quat: jax.Array  # (4,)
    home_dir: jax.Array  # (4, 3) object centre -> fingertip centre at release, palm frame
    home_dist_m: jax.Array  # (4,) their distances (both kept only with gait.reposition)


class ControlInfo(NamedTuple):
    """What the controller decided and believed this cycle (for logs and metrics)."""

    phase: gait.GaitPhase
    planned_force_n: jax.Array  # (4,)
    estimated_force_n: jax.Array  # (4,)
    contact_m: jax.Array  # (4, 3) estimated contacts, palm frame
    target_pos_m: jax.Array  # (3,)
    target_quat: jax.Array  # (4,)
    phi_m: jax.Array  # (4,) manipulability of each finger (normalised)
    phi_s: jax.Array  # stability of the next passive set (normalised)
    sigma_min: jax.Array
    phi: jax.Array  # the explored objective
    explore: exploration.ExploreState


class Params(NamedTuple):
    """Every traced number of the controller (gains, Algorithm 1 and objective settings):
    a sweep vmaps a batch of these under one compile."""

    controller: ControllerParams
    explore: exploration.ExploreParams

    @classmethod
    def from_config(cls, cfg: Config) -> Params:
        return cls(controller=ControllerParams.from_config(cfg.controller),
                   explore=exploration.ExploreParams.from_config(cfg.explore))


def _blend_plans(p3: ForcePlan, p4: ForcePlan, s) -> ForcePlan:
    d = (1.0 - s) * p3.direction + s * p4.direction
    d = unit(d)
    return ForcePlan(direction=d, magnitude_n=(1.0 - s) * p3.magnitude_n + s * p4.magnitude_n,
                     centroid_m=(1.0 - s) * p3.centroid_m + s * p4.centroid_m)


class Controller:
    """Static structure (schedule, exploration rule) plus the hand model; call init/step."""

    def __init__(self, cfg: Config, kin: K.HandKinematics):
        self.cfg = cfg
        self.kin = kin
        self.schedule = gait.schedule(cfg)
        self.params = Params.from_config(cfg)

    def init(self, z0: jax.Array, obs: Observation) -> ControllerCarry:
        ex = exploration.init(self.cfg.explore, jax.random.PRNGKey(0), 0.0, jnp.zeros(3))
        return ControllerCarry(local=local_controller.init(z0), explore=ex,
                               ref_pos_m=obs.object_pos_m, ref_quat=obs.object_quat,
                               home_dir=jnp.zeros((len(FINGERS), 3)), home_dist_m=jnp.zeros(len(FINGERS)))

    def quality(self, est, jac, next_active, params: ControllerParams | None = None):
        p = self.params.controller if params is None else params
        phi_m = jax.vmap(lambda j: grasp_quality.manipulability(j, p.char_length_m))(jac)
        next_passive = jnp.arange(len(FINGERS)) != next_active
        phi_s = grasp_quality.stability(est.point_m, next_passive, p.char_length_m)
        smin = grasp_quality.sigma_min(est.point_m, next_passive, p.char_length_m)
        return phi_m, phi_s, smin

    def _return_step(self, ph, centres, obj_pos, obj_quat, home_dir, home_dist):
        """Beyond the paper (gait.reposition), the RETURN phase after MOVE: the relaxed
        fingertip lifts off by the clearance, travels to its contact direction at release
        (palm frame, about the tracked object centre) turned `return_lead_steps` rotation
        steps against the turn, and comes down to just above the surface. With a lead of one
        step, the four steps it is then carried until its next return take it from one step
        behind to three steps past its release direction. Without RETURN the fingers ride
        round with the object, 4 steps per gait cycle, to the ends of their workspace
        (Algorithm 1 slides 1-2 mm per visit). Speed-limited; per cycle (4, 3) m."""
        g = self.cfg.gait
        s = (ph.tau + 1.0) / self.schedule.ret
        # lift in the first quarter (smoothly: the finger unloads over several cycles),
        # travel, come down in the last quarter to just above the surface: the touch is
        # left to the force loop, so the servo targets do not wind up against the object
        lift = g.reposition_clearance_m * gait.smooth(jnp.minimum(s, 1.0 - s) / RETURN_LIFT_FRACTION)
        axis = quat_to_mat(obj_quat)[:, 0]
        lead = quat_to_mat(quat_from_rotvec(-g.return_lead_steps * self.schedule.step_rad * axis))
        lifting = s < RETURN_LIFT_FRACTION
        # straight up while lifting (a sideways step would drag the tip over the surface)
        direction = jnp.where(lifting, unit(centres - obj_pos), home_dir @ lead.T)
        target = obj_pos + direction * (home_dist + lift + RETURN_HOVER_M)[:, None]
        # unload slowly: a pressed tip that jumps out releases its force in a cycle or two,
        # a kick to the three-finger grasp (measured: 0.5 N released, 0.0095 rad)
        vmax = jnp.where(lifting, RETURN_LIFT_SPEED_M_S, g.reposition_speed_m_s) * self.cfg.sim.control_dt_s
        return clip_norm(RETURN_GAIN * (target - centres), vmax)

    def step(self, c: ControllerCarry, obs: Observation, t: jax.Array, key: jax.Array,
             params: Params | None = None) -> tuple[ControllerCarry, jax.Array, ControlInfo]:
        params = self.params if params is None else params
        p, xp = params.controller, params.explore
        cfg = self.cfg
        ph = gait.at(self.schedule, t)
        local, est = local_controller.estimate_contacts(self.kin, p, c.local, obs)
        fingers = jnp.arange(len(FINGERS))
        is_active = fingers == ph.active
        p4 = plan(est.point_m, est.normal, jnp.ones(len(FINGERS), bool), p.grip_force_n, p.touch_force_n)
        p3 = plan(est.point_m, est.normal, ~is_active, p.grip_force_n, p.touch_force_n)
        fplan = _blend_plans(p3, p4, ph.blend)
        # while the fixture holds the object there is no pose to control: the reference
        # ("rotate in place") is the tracked pose at release, and eq. 1 is off. Otherwise the
        # offset between the first (noisy) reading and each later one would be integrated into
        # the servo targets against a welded object, cycle after cycle (measured: 0.6 mm of
        # tracking noise then dropped the sphere in the first visit)
        fixed = ph.phase == gait.FIXED
        ref_pos = jnp.where(fixed, obs.object_pos_m, c.ref_pos_m)
        ref_quat = jnp.where(fixed, obs.object_quat, c.ref_quat)
        target_quat = quat_mul(ref_quat, quat_from_rotvec(jnp.array([1.0, 0.0, 0.0]) * ph.rotation_rad))
        dp = local_controller.eq1_displacements(est.point_m, obs.object_pos_m, obs.object_quat, ref_pos, target_quat)
        dp = jnp.where(fixed, 0.0, dp)
        # manipulability of each fingertip (sphere centre): a function of the measured joint
        # angles alone, so the 3 mm tactile noise does not enter the finite differences
        centres = K.tip_centres(self.kin, obs.joint_pos_rad)
        jac = K.actuator_jacobians(self.kin, obs.joint_pos_rad, centres)
        phi_m, phi_s, smin = self.quality(est, jac, ph.next_active, p)
        a = jnp.maximum(ph.active, 0)
        phi = grasp_quality.objective(phi_m[a], phi_s, xp.objective_id, xp.stability_threshold,
                                      xp.superposition_weight)
        exploring = ph.phase == gait.EXPLORE
        fresh = exploration.init(cfg.explore, jax.random.fold_in(key, jnp.maximum(ph.visit, 0)), phi,
                                 est.point_m[a], xp)
        ex0 = jax.tree.map(lambda f, o: jnp.where(exploring & (ph.tau == 0), f, o), fresh, c.explore)
        ex1, velocity = exploration.step(cfg.explore, ex0, phi, est.point_m[a], est.normal[a], xp)
        ex = jax.tree.map(lambda n, o: jnp.where(exploring, n, o), ex1, c.explore)
        slide = jnp.where(exploring, velocity * cfg.sim.control_dt_s, 0.0)
        dx_extra = jnp.where(is_active[:, None], slide[None, :], 0.0)
        dp = jnp.where((is_active & exploring)[:, None], 0.0, dp)  # the slider leaves the object
        home_dir, home_dist = c.home_dir, c.home_dist_m
        force_on = None  # every force loop on
        if cfg.gait.reposition:  # the release directions, then the RETURN path
            rel = centres - obs.object_pos_m
            home_dir = jnp.where(fixed, unit(rel), home_dir)
            home_dist = jnp.where(fixed, jnp.linalg.norm(rel, axis=-1), home_dist)
            returning = is_active & (ph.phase == gait.RETURN)
            # the path is closed on the commanded tip positions (FK of the servo targets),
            # not the measured ones: integrating the error of a lagging finger into the
            # targets overshoots, and the tip lands hard (measured: 0.9 N instead of 0.1 N)
            commanded = K.tip_centres(self.kin, K.joints_from_ctrl(self.kin, local.z))
            dx_ret = self._return_step(ph, commanded, obs.object_pos_m, obs.object_quat, home_dir, home_dist)
            dp = jnp.where(returning[:, None], 0.0, dp)
            dx_extra = jnp.where(returning[:, None], dx_ret, dx_extra)
            force_on = ~returning
        local = local_controller.command(self.kin, p, local, obs, est, fplan, dp, dx_extra, force_on)
        carry = c._replace(local=local, explore=ex, ref_pos_m=ref_pos, ref_quat=ref_quat,
                           home_dir=home_dir, home_dist_m=home_dist)
        info = ControlInfo(phase=ph, planned_force_n=fplan.magnitude_n, estimated_force_n=est.force_n,
                           contact_m=est.point_m, target_pos_m=ref_pos, target_quat=target_quat,
                           phi_m=phi_m, phi_s=phi_s, sigma_min=smin, phi=phi, explore=ex)
        return carry, local.z, info
