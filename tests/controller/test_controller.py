"""The controller's init/step over Observations (the stored hand and a clean reading of the
default grasp, with the paper's noise added): jit/vmap consistency, no wind-up of tracking
noise while the fixture holds the object, the phase-gated blocks, limit-aware IK, eq. 1."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hand_fixture import noisy

from mjx_regrasp.config import ControllerConfig, EstimatorConfig, ExplorationConfig, GaitConfig
from mjx_regrasp.controller import core as controller_mod
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.params import ControlParams, params_of
from mjx_regrasp.controller.spec import ControllerSpec

SPEC = ControllerSpec(gait=GaitConfig.of_preset("paper"))  # the paper's gait: no RETURN
RETURN = ControllerSpec()  # the default gait: RETURN after each MOVE
PARAMS = ControlParams(controller=params_of(ControllerConfig()), explore=params_of(ExplorationConfig()),
                       estimator=params_of(EstimatorConfig()), gait=params_of(GaitConfig()))


@pytest.fixture(scope="module")
def params():
    return PARAMS


@pytest.fixture(scope="module")
def step_of(hand):
    """(spec, params) -> step(carry, obs, t, key) of Controller(spec) on the stored hand, jitted
    once per spec for the module's tests (each compile costs seconds on 2 cores)."""
    steps = {}

    def of(spec, params):
        if spec not in steps:
            steps[spec] = jax.jit(controller_mod.Controller(spec, hand[0]).step)
        return lambda c, o, t, k, f=steps[spec]: f(c, o, t, k, params)

    return of


def test_controller_step_jit_vmap_consistency(hand, params, step_of):
    kin, z0, clean = hand
    ctl = controller_mod.Controller(SPEC, kin)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    obs = jax.vmap(lambda k: noisy(clean, k))(keys)
    carry = jax.vmap(lambda o: ctl.init(z0, o, params))(obs)
    t = jnp.asarray(SPEC.gait.fixed_cycles + SPEC.gait.settle_cycles + 3)  # relaxing R
    batched = jax.jit(jax.vmap(lambda c, o: ctl.step(c, o, t, keys[0], params)))(carry, obs)
    single = step_of(SPEC, params)  # one compile for the three
    for i in range(3):
        one = single(jax.tree.map(lambda x, i=i: x[i], carry), jax.tree.map(lambda x, i=i: x[i], obs), t, keys[0])
        np.testing.assert_allclose(np.asarray(batched[1][i]), np.asarray(one[1]), atol=1e-6)
    # different noise, different commands
    assert not np.allclose(np.asarray(batched[1][0]), np.asarray(batched[1][1]))


def _fixed_phase(ctl, z0, params, obs, jumps, step_of):
    step = step_of(ctl.spec, params)
    clean = noisy = ctl.init(z0, obs, params)
    frames = []
    for t in range(ctl.spec.gait.fixed_cycles):
        o = obs._replace(object_pos_m=obs.object_pos_m + jumps[t])
        frames.append(np.asarray(o.object_pos_m))
        clean, z_clean, _ = step(clean, obs, jnp.asarray(t), jax.random.PRNGKey(0))
        noisy, z_noisy, _ = step(noisy, o, jnp.asarray(t), jax.random.PRNGKey(0))
        np.testing.assert_array_equal(np.asarray(z_noisy), np.asarray(z_clean))
    return step, noisy, z_noisy, o, np.array(frames)


def test_tracking_noise_does_not_wind_up_the_servo_targets_while_the_object_is_fixed(hand, params, step_of):
    """In the fixed phase the servo targets follow the force loop alone: a tracked pose that
    jumps by a millimetre every cycle changes nothing. Without the estimator the reference
    pose for the manipulation is the reading at release (before, eq. 1 integrated the
    difference between the first reading and each later one into the targets of a welded
    object); with it (the default) the mean of the frames seen while held."""
    kin, z0, clean = hand
    jumps = 1e-3 * jax.random.normal(jax.random.PRNGKey(2), (30, 3))
    for enabled in (False, True):
        ctl = controller_mod.Controller(dataclasses.replace(SPEC, estimator=EstimatorConfig(enabled=enabled)), kin)
        obs = noisy(clean, jax.random.PRNGKey(1))
        step, held, z_held, o, frames = _fixed_phase(ctl, z0, params, obs, jumps, step_of)
        ref = frames.mean(0) if enabled else frames[-1]
        np.testing.assert_allclose(np.asarray(ctl.reference(held)[0]), ref, atol=1e-6)
        # released: the next cycle's eq. 1 acts on the error against that reference
        t = jnp.asarray(ctl.spec.gait.fixed_cycles)
        _, z_next, _ = step(held, obs._replace(object_pos_m=o.object_pos_m + jnp.array([0.0, 3e-3, 0.0])), t,
                            jax.random.PRNGKey(0))
        assert not np.allclose(np.asarray(z_next), np.asarray(z_held))


def test_phase_gated_blocks_change_nothing_but_the_unlogged_info(hand, params, step_of):
    """The grasp quality and sigma_min are skipped on cycles that neither explore, hold nor
    log: the servo targets are those of a controller that computes them every cycle
    (log_every = 1), and only the skipped fields read 0."""
    kin, z0, clean = hand
    obs = noisy(clean, jax.random.PRNGKey(3))
    every = dataclasses.replace(SPEC, log_every=1)
    out = {}
    for name, c in (("gated", SPEC), ("every", every)):
        ctl = controller_mod.Controller(c, kin)
        f = step_of(c, params)
        step = lambda ca, o, t, f=f: f(ca, o, t, jax.random.PRNGKey(0))  # noqa: E731
        sch = ctl.schedule
        move = sch.fixed + sch.settle + sch.relax + 2  # the first visit's MOVE, not a logged cycle
        explore = sch.fixed + sch.settle + sch.relax + sch.move + sch.ret + 2
        assert SPEC.log_every > 1 and not bool(controller_mod.Controller(SPEC, kin).logged_cycle(move))
        carry = ctl.init(z0, obs, params)
        out[name] = {t: step(carry, obs, jnp.asarray(t)) for t in (move, explore)}
    for t, (c_g, z_g, i_g) in out["gated"].items():
        c_e, z_e, i_e = out["every"][t]
        np.testing.assert_allclose(np.asarray(z_g), np.asarray(z_e), atol=1e-7)
        np.testing.assert_allclose(np.asarray(c_g.local.z), np.asarray(c_e.local.z), atol=1e-7)
        assert float(i_e.sigma_min) > 0 and float(jnp.abs(i_e.phi_m).sum()) > 0
        if t == move:
            assert float(i_g.sigma_min) == 0 and float(jnp.abs(i_g.phi_m).sum()) == 0
        else:  # exploring: Algorithm 1 needs the quality, the log alone needs sigma_min
            np.testing.assert_allclose(np.asarray(i_g.phi_m), np.asarray(i_e.phi_m), rtol=1e-6)
            assert float(i_g.phi) == pytest.approx(float(i_e.phi), rel=1e-6) and float(i_g.sigma_min) == 0


def test_limit_aware_ik_is_the_active_finger_in_move_and_return_with_reposition_only(hand):
    """Controller.limit_aware: which fingers' IK leaves out an actuator at its limit. With
    RETURN, the active finger in MOVE and RETURN (pinned at a limit it must still back off
    and lift off); in other phases, for the passive fingers, and without RETURN at all, the
    plain step (None), as measured best (case d6)."""
    with_return = controller_mod.Controller(RETURN, hand[0])
    sch = with_return.schedule
    start = sch.fixed + sch.settle
    for tau, phase in ((2, gait.RELAX), (sch.relax + 2, gait.MOVE), (sch.relax + sch.move + 2, gait.RETURN),
                       (sch.relax + sch.move + sch.ret + 2, gait.EXPLORE)):
        ph = gait.at(sch, jnp.asarray(start + tau), RETURN.gait.rotation_step_rad)
        assert int(ph.phase) == phase
        expected = np.arange(4) == int(ph.active) if phase in (gait.MOVE, gait.RETURN) else np.zeros(4, bool)
        np.testing.assert_array_equal(np.asarray(with_return.limit_aware(ph)), expected)
    paper = controller_mod.Controller(SPEC, hand[0])
    ph = gait.at(paper.schedule, jnp.asarray(start + sch.relax + 2), SPEC.gait.rotation_step_rad)
    assert paper.limit_aware(ph) is None


def test_every_finger_but_a_returning_one_follows_eq1(hand):
    """Controller.compose: the exploring finger takes eq. 1's displacement (scaled by
    controller.explorer_eq1_weight) plus its slide (with it left out, an explorer pressed on
    by the corrected object kicked it when it let go: docs/results.md); in RETURN the
    returning finger follows its path alone."""
    ctl = controller_mod.Controller(RETURN, hand[0])
    sch = ctl.schedule
    dp = jnp.arange(12.0).reshape(4, 3) + 1.0
    slide = jnp.array([0.1, 0.2, 0.3])
    dx_return = -jnp.ones((4, 3))
    start = sch.fixed + sch.settle
    for tau, phase in ((sch.relax + sch.move + sch.ret + 2, gait.EXPLORE), (sch.relax + sch.move + 2, gait.RETURN)):
        ph = gait.at(sch, jnp.asarray(start + tau), RETURN.gait.rotation_step_rad)
        assert int(ph.phase) == phase
        active = np.arange(4) == int(ph.active)
        returning = jnp.asarray(active & (phase == gait.RETURN))
        got_dp, got_extra = ctl.compose(ph, dp, slide if phase == gait.EXPLORE else jnp.zeros(3), returning,
                                        dx_return)
        if phase == gait.EXPLORE:
            np.testing.assert_array_equal(np.asarray(got_dp), np.asarray(dp))
            np.testing.assert_array_equal(np.asarray(got_extra)[active][0], np.asarray(slide))
            np.testing.assert_array_equal(np.asarray(got_extra)[~active], 0.0)
            # controller.explorer_eq1_weight scales the explorer's share alone
            part_dp, part_extra = ctl.compose(ph, dp, slide, returning, dx_return, jnp.asarray(0.25))
            np.testing.assert_allclose(np.asarray(part_dp)[active], 0.25 * np.asarray(dp)[active])
            np.testing.assert_array_equal(np.asarray(part_dp)[~active], np.asarray(dp)[~active])
            np.testing.assert_array_equal(np.asarray(part_extra), np.asarray(got_extra))
        else:
            np.testing.assert_array_equal(np.asarray(got_dp)[active], 0.0)
            np.testing.assert_array_equal(np.asarray(got_dp)[~active], np.asarray(dp)[~active])
            np.testing.assert_array_equal(np.asarray(got_extra)[active], -1.0)


def test_a_finger_that_feels_no_touch_seeks_the_object_centre_in_explore_and_regrip_only(hand, params):
    """Controller.seek: the active finger whose filtered force reads under a quarter of the
    touch force pushes towards the tracked object centre and steps that way at
    gait.seek_speed_m_s; touching, in another phase, or passive, it keeps the plan."""
    from mjx_regrasp.controller import kinematics as K
    from mjx_regrasp.controller.force_planner import plan
    from mjx_regrasp.controller.local_controller import ContactEstimate
    from mjx_regrasp.controller.spatial import unit

    kin, _, clean = hand
    ctl = controller_mod.Controller(RETURN, kin)
    sch = ctl.schedule
    hs = K.hand_state(kin, clean.joint_pos_rad)
    normals = jnp.tile(jnp.array([0.0, 0.0, 1.0]), (4, 1))  # the last felt normals: not towards the object
    fplan = plan(hs.centres, normals, jnp.ones(4, bool), 2.0, 0.1)
    obj = clean.object_pos_m
    p = params.controller
    start = sch.fixed + sch.settle
    explore = sch.relax + sch.move + sch.ret
    phases = {gait.MOVE: sch.relax + 2, gait.RETURN: sch.relax + sch.move + 2, gait.EXPLORE: explore + 2,
              gait.REGRIP: explore + sch.explore}
    for phase, tau in phases.items():
        ph = gait.at(sch, jnp.asarray(start + tau), RETURN.gait.rotation_step_rad)
        assert int(ph.phase) == phase
        a = int(ph.active)
        for force, seeks in ((0.0, True), (0.3 * float(p.touch_force_n), False), (float(p.touch_force_n), False)):
            est = ContactEstimate(point_m=hs.centres, normal=normals, force_n=jnp.full(4, force),
                                  in_contact=jnp.zeros(4, bool))
            got, step = ctl.seek(fplan, ph, hs, est, obj, params)
            seeks = seeks and phase in (gait.EXPLORE, gait.REGRIP)
            towards = np.asarray(unit(obj - hs.centres[a]))
            want = np.asarray(fplan.direction).copy()
            if seeks:
                want[a] = towards
            np.testing.assert_allclose(np.asarray(got.direction), want, atol=1e-6)
            np.testing.assert_array_equal(np.asarray(got.magnitude_n), np.asarray(fplan.magnitude_n))
            speed = float(params.gait.seek_speed_m_s)
            np.testing.assert_allclose(np.asarray(step), towards * speed * RETURN.control_dt_s if seeks else 0.0,
                                       atol=1e-9)
    # at a speed of 0, the paper's controller: the plan as it was, and no step
    ph = gait.at(sch, jnp.asarray(start + phases[gait.EXPLORE]), RETURN.gait.rotation_step_rad)
    est = ContactEstimate(point_m=hs.centres, normal=normals, force_n=jnp.zeros(4), in_contact=jnp.zeros(4, bool))
    paper = params._replace(gait=params_of(GaitConfig.of_preset("paper")))
    assert float(paper.gait.seek_speed_m_s) == 0
    got, step = ctl.seek(fplan, ph, hs, est, obj, paper)
    np.testing.assert_array_equal(np.asarray(got.direction), np.asarray(fplan.direction))
    np.testing.assert_array_equal(np.asarray(step), 0.0)
