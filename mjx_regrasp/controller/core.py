"""The whole regrasp controller as one pure init/step pair over Observations.

Per control cycle, as the paper's block diagram (and `Controller.step`) reads:

    gait phase -> hand state (FK of the measured joints, once) -> contact estimate
    -> object-state estimate (odometry of the passive contacts + vision, estimation.py)
    -> grip (beyond the paper: it follows the load the fingertips carry, grip.py)
    -> force plan (blended between the four- and three-finger plans while a finger
       relaxes or regrips; beyond the paper, an active finger that feels no touch seeks
       the tracked object centre) -> eq. 1 displacements toward the target pose
    -> grasp quality -> Algorithm 1 for the active finger during EXPLORE
    -> RETURN path for the relaxed finger (gait.reposition only)
    -> composite position/force command -> DLS IK -> servo targets

It never receives mjx.Data or anything about the object but what its sensors read, and
this module's imports never load the simulator (tests/test_architecture.py). Eq. 1, the
reference pose and RETURN use the estimated object pose (`estimator.enabled`; else the
latest vision frame as it is).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config.schema import FINGERS
from mjx_regrasp.controller import estimation, exploration, gait, grasp_quality, grip, local_controller, reposition
from mjx_regrasp.controller import kinematics as K
from mjx_regrasp.controller.force_planner import ForcePlan, friction_plan, plan
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.params import ControlParams, ExploreParams, GaitParams
from mjx_regrasp.controller.spatial import quat_from_rotvec, quat_mul, unit
from mjx_regrasp.controller.spec import ControllerSpec

X_AXIS = (1.0, 0.0, 0.0)  # the paper rotates about the object's own x axis
# under this fraction of the touch force the active finger's filtered force reads as no touch
# (the paper's 0.1 N force noise: the EMA's spread is 0.033 N, 2.3 of them below 0.1 N)
SEEK_FORCE_FRACTION = 0.25


class ControllerCarry(NamedTuple):
    local: local_controller.ControllerState
    explore: exploration.ExploreState
    estimator: estimation.EstimatorState
    # the believed pose at release ("rotate in place"), without the estimator: its filter holds
    # its own reference (corrected by every later frame), and these are None
    ref_pos_m: jax.Array | None  # (3,)
    ref_quat: jax.Array | None  # (4,)
    phi_s_ref: jax.Array  # (4,) phi_s of each three-finger set (all but finger i) at release
    release: reposition.ReleaseMemory  # fingertip directions at release (kept with gait.reposition)
    grip: grip.GripState


class ControlInfo(NamedTuple):
    """What the controller decided and believed this cycle (for logs and metrics). The
    quality fields (phi_m, phi_s, phi, stability_branch) are computed on EXPLORE, FIXED and
    logged cycles (`Controller.logged_cycle`), sigma_min on logged cycles; elsewhere they
    read 0: nothing but the log would see them."""

    phase: gait.GaitPhase
    planned_force_n: jax.Array  # (4,)
    estimated_force_n: jax.Array  # (4,)
    contact_m: jax.Array  # (4, 3) estimated contacts, palm frame
    target_pos_m: jax.Array  # (3,)
    target_quat: jax.Array  # (4,)
    phi_m: jax.Array  # (4,) manipulability of each finger (normalised)
    phi_s: jax.Array  # stability of the next passive set, relative to its value at release
    sigma_min: jax.Array
    phi: jax.Array  # the explored objective
    stability_branch: jax.Array  # () bool: the objective follows phi_s this cycle
    explore: exploration.ExploreState
    object_pos_m: jax.Array  # (3,) the pose the controller used (estimate or vision)
    object_quat: jax.Array  # (4,)
    odom_scale: jax.Array  # (3,) the estimator's creep factors k, per palm axis
    odom_rotvec_rad: jax.Array  # (3,) the grasp's rotation in this cycle (palm frame)


class Quality(NamedTuple):
    phi_m: jax.Array  # (4,)
    phi_s: jax.Array
    phi: jax.Array  # the objective Algorithm 1 follows for the active finger
    stability_branch: jax.Array  # () bool
    phi_s_sets: jax.Array  # (4,) raw phi_s of every three-finger set (for the reference)


class PoseTargets(NamedTuple):
    ref_pos_m: jax.Array
    ref_quat: jax.Array
    target_quat: jax.Array
    dp_m: jax.Array  # (4, 3) eq. 1 displacements


def _when(pred: jax.Array, fn, *args):
    """fn(*args) where `pred`, else zeros of its shapes. The gait phase is a function of the
    unbatched cycle index, so under vmap this stays a real branch and skips the work (a
    jnp.where would compute both sides)."""
    def zeros(*a):
        return jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(fn, *a))

    return jax.lax.cond(pred, fn, zeros, *args)


def _blend_plans(p3: ForcePlan, p4: ForcePlan, s) -> ForcePlan:
    d = unit((1.0 - s) * p3.direction + s * p4.direction)
    return ForcePlan(direction=d, magnitude_n=(1.0 - s) * p3.magnitude_n + s * p4.magnitude_n,
                     centroid_m=(1.0 - s) * p3.centroid_m + s * p4.centroid_m)


class Controller:
    """Static structure (schedule, exploration rule, gait options) plus the hand model;
    every traced number comes in `params` at each step."""

    def __init__(self, spec: ControllerSpec, kin: K.HandKinematics):
        self.spec = spec
        self.kin = kin
        self.schedule = gait.schedule(spec)
        self.log_every = spec.log_every
        # without the estimator the carry holds the reference pose; with it the filter does
        self.own_reference = not spec.estimator.enabled

    def logged_cycle(self, t: jax.Array) -> jax.Array:
        """The cycles whose ControlInfo the episode log keeps (the last of each block of
        log_every, and the padded tail at t = total - 1)."""
        return (t % self.log_every == self.log_every - 1) | (t >= self.schedule.total - 1)

    def init(self, z0: jax.Array, obs: Observation, params: ControlParams) -> ControllerCarry:
        ex = exploration.init(self.spec.explore, params.explore, jax.random.PRNGKey(0), 0.0, jnp.zeros(3))
        es = estimation.init(obs, params.estimator)
        own = self.own_reference
        return ControllerCarry(local=local_controller.init(z0), explore=ex, estimator=es,
                               ref_pos_m=obs.object_pos_m if own else None,
                               ref_quat=obs.object_quat if own else None,
                               phi_s_ref=jnp.ones(len(FINGERS)), release=reposition.init(), grip=grip.init(params))

    def reference(self, c: ControllerCarry) -> tuple[jax.Array, jax.Array]:
        """The believed pose at release, the one place it is held: the filter's reference with
        the estimator, else the carry's."""
        if self.own_reference:
            return c.ref_pos_m, c.ref_quat
        return c.estimator.ref_pos_m, c.estimator.ref_quat

    def step(self, c: ControllerCarry, obs: Observation, t: jax.Array, key: jax.Array,
             params: ControlParams) -> tuple[ControllerCarry, jax.Array, ControlInfo]:
        """One control cycle, block by block as the paper's diagram (each block gates itself
        on the phase); returns (carry, servo targets (14,), what it decided and believed)."""
        p = params.controller
        ph = gait.at(self.schedule, t, params.gait.rotation_step_rad)
        hand = K.hand_state(self.kin, obs.joint_pos_rad)
        local, est = local_controller.estimate_contacts(self.kin, p, c.local, obs, hand)
        es, obj_pos, obj_quat = self.estimate_object(c.estimator, obs, ph, hand, est, params)
        grip_state = grip.step(c.grip, obs, ph, params, self.spec.control_dt_s)
        fplan, dx_seek = self.seek(self.force_plan(est, ph, grip_state.grip_n, params), ph, hand, est, obj_pos,
                                   params)
        pose = self.pose_targets(self.reference(c._replace(estimator=es)), obj_pos, obj_quat, ph, est)
        q, sigma_min, phi_s_ref = self.quality(c.phi_s_ref, hand, est, ph, t, params)
        ex, slide = self.explore(c.explore, ph, q, est, key, params.explore)
        release, returning, dx_return = self.reposition(c.release, ph, local.z, hand, obs, obj_pos, obj_quat,
                                                         params.gait)
        dp, dx_extra = self.compose(ph, pose.dp_m, slide + dx_seek, returning, dx_return, p.explorer_eq1_weight)
        local = local_controller.command(self.kin, p, local, hand, est, fplan, dp, dx_extra, ~returning,
                                         self.limit_aware(ph))
        own = self.own_reference
        carry = ControllerCarry(local=local, explore=ex, estimator=es,
                                ref_pos_m=pose.ref_pos_m if own else None,
                                ref_quat=pose.ref_quat if own else None, phi_s_ref=phi_s_ref, release=release,
                                grip=grip_state)
        info = ControlInfo(phase=ph, planned_force_n=fplan.magnitude_n, estimated_force_n=est.force_n,
                           contact_m=est.point_m, target_pos_m=pose.ref_pos_m, target_quat=pose.target_quat,
                           phi_m=q.phi_m, phi_s=q.phi_s, sigma_min=sigma_min, phi=q.phi,
                           stability_branch=q.stability_branch, explore=ex, object_pos_m=obj_pos,
                           object_quat=obj_quat, odom_scale=es.odom_scale,
                           odom_rotvec_rad=es.odom_rotvec_rad)
        return carry, local.z, info

    # ------------------------------------------------------------- the blocks of step

    def estimate_object(self, es: estimation.EstimatorState, obs: Observation, ph: gait.GaitPhase,
                        hand: K.HandState, est: local_controller.ContactEstimate, params: ControlParams):
        """The object pose the controller acts on: the filter's estimate, with the passive
        fingers reported in contact as its odometry, or (estimator off) the latest frame."""
        cfg = self.spec.estimator
        if not cfg.enabled:
            return es, obs.object_pos_m, obs.object_quat
        passive = jnp.arange(len(FINGERS)) != ph.active
        holding = ph.phase == gait.FIXED  # the fixture holds the object: no odometry
        odo = estimation.OdometryInput(centres_m=hand.centres, rot=hand.rot, contact_m=est.point_m,
                                       valid=passive & obs.in_contact & ~holding)
        es = estimation.step(cfg, params.estimator, es, obs, odo, holding)
        return es, es.pos_m, es.quat

    def force_plan(self, est: local_controller.ContactEstimate, ph: gait.GaitPhase, grip_n: jax.Array,
                   params: ControlParams) -> ForcePlan:
        """Forces through the passive contacts' centroid (or, `controller.force_plan =
        "friction"`, the three-finger sets' internal forces furthest inside the friction
        cones), their mean the grip; the active finger at the touch force."""
        p = params.controller
        is_active = jnp.arange(len(FINGERS)) == ph.active
        p4 = plan(est.point_m, est.normal, jnp.ones(len(FINGERS), bool), grip_n, p.touch_force_n)
        if self.spec.controller.force_plan == "friction":
            p3 = friction_plan(est.point_m, est.normal, ~is_active, grip_n, p.touch_force_n,
                               p.friction_plan_min_share, p.friction_plan_sharpness)
        else:
            p3 = plan(est.point_m, est.normal, ~is_active, grip_n, p.touch_force_n)
        return _blend_plans(p3, p4, ph.blend)

    def seek(self, fplan: ForcePlan, ph: gait.GaitPhase, hand: K.HandState, est: local_controller.ContactEstimate,
             obj_pos: jax.Array, params: ControlParams) -> tuple[ForcePlan, jax.Array]:
        """The active finger in EXPLORE or REGRIP that feels no touch (its filtered force under
        SEEK_FORCE_FRACTION of the touch force) pushes towards the tracked object centre, not
        along the contact normal it last felt (a direction that needs no touch),
        and approaches at gait.seek_speed_m_s beside the force loop (alone it closes 0.03 mm a
        cycle); at a speed of 0 the paper's force loop alone.
        Why: a thumb that RETURN brings down 1 mm above a 6 cm sphere hovered there through
        EXPLORE while the three-finger hold crept and let go (docs/results.md). Returns the
        plan and the approach step (3,), m, of the active finger."""
        a = jnp.maximum(ph.active, 0)
        speed = params.gait.seek_speed_m_s
        free = ((ph.active >= 0) & ((ph.phase == gait.EXPLORE) | (ph.phase == gait.REGRIP)) & (speed > 0)
                & (est.force_n[a] < SEEK_FORCE_FRACTION * params.controller.touch_force_n))
        towards = unit(obj_pos - hand.centres[a])
        direction = fplan.direction.at[a].set(jnp.where(free, towards, fplan.direction[a]))
        step = jnp.where(free, speed * self.spec.control_dt_s, 0.0) * towards
        return fplan._replace(direction=direction), step

    def pose_targets(self, reference: tuple[jax.Array, jax.Array], obj_pos: jax.Array, obj_quat: jax.Array,
                     ph: gait.GaitPhase, est: local_controller.ContactEstimate) -> PoseTargets:
        """The target pose (the reference turned by the gait's rotation) and eq. 1.

        While the fixture holds the object there is no pose to control: the reference
        ("rotate in place") is the tracked pose at release, and eq. 1 is off. Otherwise the
        offset between the first (noisy) reading and each later one would be integrated into
        the servo targets against a welded object, cycle after cycle (measured: 0.6 mm of
        tracking noise then dropped the sphere in the first visit)."""
        fixed = ph.phase == gait.FIXED
        ref_pos = jnp.where(fixed, obj_pos, reference[0])
        ref_quat = jnp.where(fixed, obj_quat, reference[1])
        target_quat = quat_mul(ref_quat, quat_from_rotvec(jnp.array(X_AXIS) * ph.rotation_rad))
        dp = local_controller.eq1_displacements(est.point_m, obj_pos, obj_quat, ref_pos, target_quat)
        return PoseTargets(ref_pos_m=ref_pos, ref_quat=ref_quat, target_quat=target_quat,
                           dp_m=jnp.where(fixed, 0.0, dp))

    def quality(self, phi_s_ref: jax.Array, hand: K.HandState, est: local_controller.ContactEstimate,
                ph: gait.GaitPhase, t: jax.Array, params: ControlParams) -> tuple[Quality, jax.Array, jax.Array]:
        """The grasp quality, sigma_min and the phi_s reference. The quality feeds Algorithm 1
        (EXPLORE), the reference (FIXED: each set's phi_s at release) and the log; on other
        cycles it is skipped and reads 0. sigma_min (an eigendecomposition) is only logged:
        Fig. 6's third curve."""
        fixed = ph.phase == gait.FIXED
        needs_quality = fixed | (ph.phase == gait.EXPLORE) | self.logged_cycle(t)
        q = _when(needs_quality, lambda h, e, r: self.quality_measures(h, e, ph, r, params), hand, est, phi_s_ref)
        sigma_min = _when(self.logged_cycle(t), grasp_quality.sigma_min, est.point_m,
                          jnp.arange(len(FINGERS)) != ph.next_active, params.controller.char_length_m)
        return q, sigma_min, jnp.where(fixed, q.phi_s_sets, phi_s_ref)

    def quality_measures(self, hand: K.HandState, est: local_controller.ContactEstimate, ph: gait.GaitPhase,
                         phi_s_ref: jax.Array, params: ControlParams) -> Quality:
        """phi_m of every fingertip (at its sphere centre: a function of the measured joints
        alone, so the 3 mm tactile noise does not enter the finite differences), phi_s of the
        next passive set, and the objective for the active finger. phi_s is
        relative to the same set's phi_s at release (`phi_s_ref`), so the threshold is a
        fraction of the initial stability whatever the grasp's size (grasp_quality.py)."""
        p, xp = params.controller, params.explore
        jac = K.jacobians_at(self.kin, hand, hand.centres)
        phi_m = jax.vmap(lambda j: grasp_quality.manipulability(j, p.char_length_m))(jac)
        sets = grasp_quality.stability_of_sets(est.point_m, p.char_length_m)
        phi_s = sets[ph.next_active] / jnp.maximum(phi_s_ref[ph.next_active], 1e-30)
        a = jnp.maximum(ph.active, 0)
        phi = grasp_quality.objective(phi_m[a], phi_s, xp.objective, xp.stability_threshold, xp.superposition_weight)
        branch = grasp_quality.on_stability_branch(phi_s, xp.objective, xp.stability_threshold)
        return Quality(phi_m=phi_m, phi_s=phi_s, phi=phi, stability_branch=branch, phi_s_sets=sets)

    def explore(self, ex: exploration.ExploreState, ph: gait.GaitPhase, q: Quality,
                est: local_controller.ContactEstimate, key: jax.Array,
                xp: ExploreParams) -> tuple[exploration.ExploreState, jax.Array]:
        """Algorithm 1 for the active finger while EXPLORE lasts (a fresh start, with the
        visit's random initial gradient, at its first cycle; a restart of its differences
        where the hierarchy changes branch); the slide step (3,), m."""
        a = jnp.maximum(ph.active, 0)
        exploring = ph.phase == gait.EXPLORE

        def explore_step(ex, phi, point, normal, branch):
            fresh = exploration.init(self.spec.explore, xp, jax.random.fold_in(key, jnp.maximum(ph.visit, 0)), phi,
                                     point, branch)
            ex0 = jax.tree.map(lambda f, o: jnp.where(ph.tau == 0, f, o), fresh, ex)
            ex1, velocity = exploration.step(self.spec.explore, xp, ex0, phi, point, normal, branch)
            return ex1, velocity * self.spec.control_dt_s

        def hold(ex, *_):
            return ex, jnp.zeros(3, est.point_m.dtype)

        return jax.lax.cond(exploring, explore_step, hold, ex, q.phi, est.point_m[a], est.normal[a],
                            q.stability_branch.astype(jnp.int32))

    def reposition(self, release: reposition.ReleaseMemory, ph: gait.GaitPhase, z: jax.Array, hand: K.HandState,
                   obs: Observation, obj_pos: jax.Array, obj_quat: jax.Array, p: GaitParams):
        """RETURN (gait.reposition only): remember each fingertip's direction at release; in
        RETURN the active finger's path back to it, from its commanded (not measured) tip.
        Returns (memory, which finger returns (4,), its Cartesian step (4, 3))."""
        if not self.spec.gait.reposition:
            return release, jnp.zeros(len(FINGERS), bool), jnp.zeros((len(FINGERS), 3))
        release = reposition.remember(release, ph.phase == gait.FIXED, hand.centres, obj_pos)
        returning = (jnp.arange(len(FINGERS)) == ph.active) & (ph.phase == gait.RETURN)

        def return_path(z, pos, quat, mem, touching, centres):
            commanded = K.tip_centres(self.kin, K.joints_from_ctrl(self.kin, z))
            return reposition.step(self.spec.gait, self.schedule, self.spec.control_dt_s, p.rotation_step_rad, ph,
                                   commanded, pos, quat, mem, touching, centres)

        dx = _when(ph.phase == gait.RETURN, return_path, z, obj_pos, obj_quat, release, obs.in_contact, hand.centres)
        return release, returning, dx

    def limit_aware(self, ph: gait.GaitPhase) -> jax.Array | None:
        """(4,) the fingers whose IK leaves out an actuator at its limit (kinematics.
        dls_step_within_limits): with RETURN, the active finger in MOVE and RETURN. Why:
        the 720 deg runs' worst errors came from the fore finger's first visit, its abduction
        at its limit after three steps of carry, pressed on by the object at 0.7-0.8 N
        against its 0.1 N and kicking the object (0.012-0.017 rad) when RETURN pulled it
        off. Measured (case e, the 8 worst of 64 episodes at 36 gait cycles): 0/8 within
        both bounds with the plain clip, 1/8 limit-aware in RETURN only, 4/8 in MOVE and
        RETURN. Not without RETURN: there it made case d6 worse (41/64 within both bounds
        with the plain clip, 19/64 with the active finger limit-aware in MOVE, 7/64 with
        every finger limit-aware always). None without RETURN: the plain step."""
        if not self.spec.gait.reposition:
            return None
        return (jnp.arange(len(FINGERS)) == ph.active) & ((ph.phase == gait.MOVE) | (ph.phase == gait.RETURN))

    def compose(self, ph: gait.GaitPhase, dp: jax.Array, slide: jax.Array, returning: jax.Array,
                dx_return: jax.Array, explorer_eq1_weight: jax.Array = 1.0) -> tuple[jax.Array, jax.Array]:
        """Per finger: which eq. 1 displacement and which extra Cartesian step it takes.
        Every finger follows eq. 1 (the object's pose correction carried to its contact),
        the exploring finger too (by `controller.explorer_eq1_weight`, default all of it),
        with its slide added: when the passive fingers push the object back towards its
        target, the explorer gives way with it instead of standing as a wall that the object
        is pressed against and then released from (measured in docs/results.md, "the
        explorer in eq. 1"). A returning finger follows its RETURN path alone."""
        is_active = jnp.arange(len(FINGERS)) == ph.active
        exploring = is_active & (ph.phase == gait.EXPLORE)
        dx_extra = jnp.where(is_active[:, None], slide[None, :], 0.0)
        dp = jnp.where(exploring[:, None], explorer_eq1_weight * dp, dp)
        dp = jnp.where(returning[:, None], 0.0, dp)
        dx_extra = jnp.where(returning[:, None], dx_return, dx_extra)
        return dp, dx_extra
