"""The object-state estimator on synthetic rigid motions: a held phase, then a grasp that
turns the object while its tips see only part of the turn (creep), vision with noise, bias,
rate and latency. What is asserted is what estimation.py documents: it converges, its error
stays bounded, the creep factor is learned, a constant vision bias is not observable."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import EstimatorConfig, load_config
from mjx_regrasp.controller import estimation
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.params import params_of
from mjx_regrasp.controller.spatial import quat_from_mat, quat_from_rotvec, quat_mul, quat_to_mat, quat_to_rotvec

HELD = 30  # cycles with the object held still (the gait's fixed phase)
CYCLES = 330
TURN_RAD = 0.35  # about palm y over the moving part, in four smooth steps
TIP_SHARE = 0.8  # the tips see 0.8 of the object's turn: the creep factor k_y = 0.25
TIPS_LOCAL = np.array([[0.035, 0.0, 0.0], [-0.03, 0.0, 0.018], [-0.03, 0.0, -0.018], [0.0, 0.0, 0.035]])


def _turn(t):
    """Commanded rotation about palm y (rad) at cycle t: 4 smoothstep ramps of 50 cycles."""
    u = np.clip((t - HELD) / 75.0, 0, 4)
    k, f = np.floor(u), u - np.floor(u)
    ramp = np.clip(f / (50 / 75), 0, 1)
    return TURN_RAD / 4 * (k + ramp * ramp * (3 - 2 * ramp))


def _world(seed, pos_std, rot_std, bias_pos=(0.0, 0.0, 0.0), bias_rot=(0.0, 0.0, 0.0), rate_every=1, latency=0,
           slip_rad=(0.0, 0.0, 0.0)):
    """Per cycle: the true pose, the tips (rotating TIP_SHARE of the turn about the object
    centre), and the frame delivered (noisy, biased, every `rate_every` cycles, `latency` late).
    `slip_rad`: after release the object also turns on the grasp by this much per cycle (palm
    frame), which the tips do not see."""
    rng = np.random.default_rng(seed)
    bias_pos, bias_rot = np.asarray(bias_pos), np.asarray(bias_rot)
    p0 = np.array([0.01, -0.04, 0.126])
    q0 = np.array([0.5, 0.5, 0.5, 0.5])
    axis = np.array([0.0, 1.0, 0.0])
    t = np.arange(CYCLES)
    th = _turn(t)[:, None]
    # every cycle at once (one call per function: eager calls cycle by cycle cost seconds)
    slip = quat_from_rotvec(jnp.asarray(np.asarray(slip_rad) * np.maximum(t - HELD, 0)[:, None]))
    true_q = np.asarray(quat_mul(slip, quat_mul(quat_from_rotvec(jnp.asarray(axis * th)), jnp.asarray(q0))))
    true_p = np.tile(p0, (CYCLES, 1))
    r_tip = np.asarray(quat_to_mat(quat_from_rotvec(jnp.asarray(axis * th * TIP_SHARE))))
    tips = p0 + np.einsum("kj,tij->tki", TIPS_LOCAL, r_tip)
    draws = rng.standard_normal((CYCLES, 2, 3))  # per cycle: position, then rotation noise
    zp = p0 + bias_pos + pos_std * draws[:, 0]
    zq = np.asarray(quat_mul(jnp.asarray(true_q), quat_from_rotvec(jnp.asarray(bias_rot + rot_std * draws[:, 1]))))
    frames_p, frames_q, fresh = [], [], []
    for i in t:
        j = max(i - latency, 0)  # the frame captured `latency` cycles ago
        new = j % rate_every == 0 and i >= latency
        frames_p.append(zp[j] if new or not frames_p else frames_p[-1])
        frames_q.append(zq[j] if new or not frames_q else frames_q[-1])
        fresh.append(new or i == 0)
    return (np.array(true_p), np.array(true_q), np.array(tips), np.array(frames_p), np.array(frames_q),
            np.array(fresh))


def _point_tips(pts, valid):
    """The synthetic tips are points (no orientation, touching at their centres): every
    odometry model then reads the rigid motion of the points."""
    return estimation.OdometryInput(centres_m=pts, rot=jnp.tile(jnp.eye(3), (4, 1, 1)), contact_m=pts, valid=valid)


# the synthetic tips creep by construction (TIP_SHARE): the creep factors on (for "tips"
# odometry or creeping contacts; the default rolling model at impratio 100 has them off)
CREEP_FACTORS = ["estimator.odom_scale_std=0.5", "estimator.odom_scale_walk_std=1e-3"]


def _run(world, overrides=(), latency=0, creep_factors=True):
    cfg = load_config(overrides=[*(CREEP_FACTORS if creep_factors else []), *overrides])
    p = params_of(cfg.estimator)._replace(vision_latency_cycles=jnp.asarray(latency))  # as the world tells it
    _, _, tips, fp, fq, fresh = world
    obs = Observation(in_contact=jnp.ones((CYCLES, 4), bool), contact_pos_m=jnp.zeros((CYCLES, 4, 3)),
                      contact_normal=jnp.zeros((CYCLES, 4, 3)), normal_force_n=jnp.zeros((CYCLES, 4)),
                      contact_force_n=jnp.zeros((CYCLES, 4, 3)),
                      object_pos_m=jnp.asarray(fp), object_quat=jnp.asarray(fq), vision_fresh=jnp.asarray(fresh),
                      joint_pos_rad=jnp.zeros((CYCLES, 17)))
    s0 = estimation.init(jax.tree.map(lambda x: x[0], obs), p)
    return _filter(cfg.estimator)(s0, p, obs, jnp.asarray(tips))


@functools.cache
def _filter(est: EstimatorConfig):
    """The filter over the synthetic world, compiled once per estimator config (the world,
    its initial state and the params are arguments): the tests share a handful of programs."""
    valid = jnp.array([True, True, True, False])  # three passive fingers

    def run(s0, p, obs, tips):
        def body(s, x):
            o, pts, t = x
            holding = t < HELD
            s = estimation.step(est, p, s, o, _point_tips(pts, valid & ~holding), holding)
            return s, (s.pos_m, s.quat, s.odom_scale, s.ref_pos_m, s.ref_quat)

        return jax.lax.scan(body, s0, (obs, tips, jnp.arange(CYCLES)))

    return jax.jit(run)


def _errors(world, out):
    tp, tq, *_ = world
    pos, quat = np.asarray(out[1][0]), np.asarray(out[1][1])
    ep = np.linalg.norm(pos - tp, axis=-1)
    conj = jnp.asarray(quat) * jnp.array([1, -1, -1, -1])
    er = np.linalg.norm(np.asarray(quat_to_rotvec(quat_mul(jnp.asarray(tq), conj))), axis=-1)
    return ep, er


# bounds with margin over what the filter gave on these motions when the test was written
# (the defaults, seeds 0-5, worst: 0.54 mm and 0.0097 rad max, 0.33 mm and 0.0034 rad RMS;
# exact vision 6e-6 rad; 30 Hz-like frames 3 cycles late, seeds 0-2: 0.56 mm, 0.0155 rad)
NOISY_POS_MAX_M = 0.8e-3
NOISY_ROT_MAX_RAD = 0.013
NOISY_POS_RMS_M = 0.45e-3
NOISY_ROT_RMS_RAD = 0.005
EXACT_ROT_MAX_RAD = 1e-4
LATE_POS_MAX_M = 0.8e-3
LATE_ROT_MAX_RAD = 0.02


@pytest.mark.parametrize("seed", [0, 1])
def test_noisy_vision_converges_and_stays_bounded(seed):
    world = _world(seed, 1e-3, 0.01)
    out = _run(world)
    ep, er = _errors(world, out)
    after = slice(HELD, None)
    assert ep[after].max() < NOISY_POS_MAX_M and er[after].max() < NOISY_ROT_MAX_RAD
    # a raw frame's error is 1.6 mm, 0.016 rad (norms of 1 mm, 0.01 rad per axis)
    assert np.sqrt((ep[after] ** 2).mean()) < NOISY_POS_RMS_M and np.sqrt((er[after] ** 2).mean()) < NOISY_ROT_RMS_RAD


def test_exact_vision_is_followed_closely_and_creep_is_learned():
    world = _world(0, 0.0, 0.0)
    out = _run(world)
    ep, er = _errors(world, out)
    assert er[HELD:].max() < EXACT_ROT_MAX_RAD
    k = np.asarray(out[1][2])[-1]
    assert k[1] == pytest.approx(1 / TIP_SHARE - 1, abs=0.05)  # the object turns 1.25 x the tips
    off = _run(world, creep_factors=False)  # the defaults: no creep state, k stays 0
    assert not np.any(np.asarray(off[1][2]))


def test_without_odometry_the_same_turn_lags():
    """The odometry is what keeps the estimate up with the turn: with none (a constant-pose
    model) the same noisy vision leaves errors several times larger."""
    world = _world(0, 1e-3, 0.01)
    _, er_with = _errors(world, _run(world))
    _, er_none = _errors(world, _run(world, ["estimator.odometry=none"]))
    assert er_none[HELD:].max() > 3 * er_with[HELD:].max()


SLIP_RAD = (1e-4, 0.0, -5e-5)  # per cycle: MuJoCo's soft-friction creep at impratio 10 (docs/results.md)
# the settings for creeping contacts (sim.impratio = 10):
# the odometry's per-cycle noise and the drift states on; the default (impratio 100) has them off
CREEPING = ["estimator.odom_rot_std_rad=3e-4", "estimator.odom_pos_std_m=1e-5"]
DRIFT = [*CREEPING, "estimator.drift_pos_std_m=1e-6", "estimator.drift_rot_std_rad=3e-5",
         "estimator.drift_pos_walk_std_m=1e-7", "estimator.drift_rot_walk_std_rad=3e-6"]
NO_DRIFT = [*CREEPING, "estimator.drift_pos_std_m=0", "estimator.drift_rot_std_rad=0",
            "estimator.drift_pos_walk_std_m=0", "estimator.drift_rot_walk_std_rad=0"]


# with the drift state, the last 100 cycles' RMS error is 0.77 of the error without it
# (seed 0; seeds 1 and 2: 0.88, 0.81): the per-cycle odometry
# noise (3e-4 rad) already lets the filter follow a slip this slow, so the gain is modest
DRIFT_RMS_RATIO = 0.95
DRIFT_ATOL_RAD = 0.5 * float(np.linalg.norm(SLIP_RAD))  # 300 cycles of 0.01 rad frames


def test_a_steady_slip_on_the_grasp_is_learned_as_a_drift_rate():
    """The object turns on the grasp at a constant rate the tips cannot see: the drift state
    learns the rate from vision, and its estimate stays closer to the truth than without it."""
    world = _world(0, 1e-3, 0.01, slip_rad=SLIP_RAD)
    out = _run(world, DRIFT)
    _, er = _errors(world, out)
    off = _run(world, NO_DRIFT)
    _, er_off = _errors(world, off)
    late = slice(CYCLES - 100, None)
    assert np.sqrt((er[late] ** 2).mean()) < DRIFT_RMS_RATIO * np.sqrt((er_off[late] ** 2).mean())
    np.testing.assert_allclose(np.asarray(out[0].drift_rot_rad), SLIP_RAD, atol=DRIFT_ATOL_RAD)
    assert not np.any(np.asarray(off[0].drift_rot_rad))  # all four std's 0: the rate stays zero


def test_constant_vision_bias_is_not_observable():
    """Documented: both inputs agree on motion, so a constant vision offset passes into the
    estimate (the estimate converges to truth + bias)."""
    bias = np.array([0.002, 0.0, 0.0])
    world = _world(0, 0.0, 0.0, bias_pos=bias)
    pos = np.asarray(_run(world)[1][0])
    np.testing.assert_allclose(pos[HELD:] - world[0][HELD:], np.broadcast_to(bias, pos[HELD:].shape), atol=2e-4)


def test_slow_late_vision_still_converges_and_the_latency_model_helps():
    """30 Hz-like frames (every 3rd cycle) delivered 3 cycles late, the filter built for L=3;
    the same filter built for no latency (innovations against the present estimate) does worse."""
    world = _world(0, 1e-3, 0.01, rate_every=3, latency=3)
    ep, er = _errors(world, _run(world, ["noise.vision_latency_cycles=3"], latency=3))
    assert ep[HELD:].max() < LATE_POS_MAX_M and er[HELD:].max() < LATE_ROT_MAX_RAD
    _, er_naive = _errors(world, _run(world, latency=0))
    assert er_naive[HELD:].max() > er[HELD:].max()


def test_held_phase_measures_the_vision_noise_and_clones_the_reference():
    world = _world(3, 1e-3, 0.01)
    cfg = load_config()
    p = params_of(cfg.estimator)
    out = _run(world)
    s = out[0]
    # pooled over 3 axes x 29 degrees of freedom: about 15 % standard error of a variance
    np.testing.assert_allclose(np.sqrt(np.asarray(s.vision_var)), [1e-3, 0.01], rtol=0.3)
    # the reference is corrected after release: closer to the true release pose than the
    # mean of the held frames alone
    held_mean = world[3][:HELD].mean(0)
    ref = np.asarray(out[1][3])[-1]
    assert np.linalg.norm(ref - world[0][HELD - 1]) < np.linalg.norm(held_mean - world[0][HELD - 1])
    assert float(p.vision_pos_std_min_m) > 0


def test_kabsch_recovers_a_rigid_motion_and_quat_from_mat_inverts_quat_to_mat():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 3))
    q = quat_from_rotvec(jnp.asarray([0.3, -0.2, 0.5]))
    r = np.asarray(quat_to_mat(q))
    b = (a - a.mean(0)) @ r.T + np.array([0.1, 0.2, 0.3])
    rf, ca, cb = estimation.kabsch(jnp.asarray(a), jnp.asarray(b), jnp.ones(4))
    np.testing.assert_allclose(np.asarray(rf), r, atol=1e-5)
    for rv in ([0.0, 0.0, 0.0], [3.0, 0.1, 0.0], [0.1, -3.1, 0.2], [0.0, 0.2, 3.1]):
        q = quat_from_rotvec(jnp.asarray(rv))
        q2 = quat_from_mat(quat_to_mat(q))
        assert abs(float(jnp.dot(q, q2))) == pytest.approx(1.0, abs=1e-5)


def test_step_is_the_same_under_vmap_and_jit():
    world = _world(0, 1e-3, 0.01)
    cfg = EstimatorConfig()
    p = params_of(cfg)
    obs = Observation(in_contact=jnp.ones(4, bool), contact_pos_m=jnp.zeros((4, 3)), contact_normal=jnp.zeros((4, 3)),
                      normal_force_n=jnp.zeros(4), contact_force_n=jnp.zeros((4, 3)),
                      object_pos_m=jnp.asarray(world[3][50]),
                      object_quat=jnp.asarray(world[4][50]), vision_fresh=jnp.asarray(True),
                      joint_pos_rad=jnp.zeros(17))
    s = estimation.init(obs, p)
    pts = jnp.stack([jnp.asarray(world[2][49]), jnp.asarray(world[2][50])])
    valid = jnp.ones(4, bool)
    one = jax.jit(lambda s, x: estimation.step(cfg, p, s, obs, _point_tips(x, valid), jnp.asarray(False)))(s, pts[1])
    both = jax.jit(jax.vmap(lambda x: estimation.step(cfg, p, s, obs, _point_tips(x, valid), jnp.asarray(False))))(pts)
    np.testing.assert_allclose(np.asarray(both.pos_m[1]), np.asarray(one.pos_m), atol=1e-7)


# rolling without slip, analytically: a sphere of radius R (centre o) touched by three
# fingertip spheres of radius r; first-order motions, so the fit is exact to second order
ROLL_R_M, TIP_R_M = 0.025, 0.01
ROLL_DIRS = np.array([[1.0, 0.0, 0.2], [-0.5, 0.8, 0.1], [-0.5, -0.8, 0.3], [0.0, 0.0, 1.0]])
ROLL_REL_TOL = 1e-3  # second-order terms of a 1e-3 rad step, relative to the step


def _rolling_step(rng, d_obj_rad, d_pos_m):
    """Tips moved by rolling the object by (d_pos_m, d_obj_rad), each turning by its own
    random small rotation (the rolling constraint holds for any tip rotation)."""
    o = np.array([0.01, -0.04, 0.126])
    u = ROLL_DIRS / np.linalg.norm(ROLL_DIRS, axis=1, keepdims=True)
    c0 = o + (ROLL_R_M + TIP_R_M) * u
    contact = o + ROLL_R_M * u
    d_tip = 1e-3 * rng.standard_normal((4, 3))
    dc = d_pos_m + ROLL_R_M * np.cross(d_obj_rad, u) + TIP_R_M * np.cross(d_tip, u)
    rot1 = np.stack([np.asarray(quat_to_mat(quat_from_rotvec(jnp.asarray(v)))) for v in d_tip])
    return o, c0, contact, c0 + dc, rot1


def test_rolling_motion_recovers_the_object_rolled_by_the_tips():
    rng = np.random.default_rng(0)
    d_obj, d_pos = np.array([1e-3, -4e-4, 2e-4]), np.array([2e-5, -1e-5, 3e-5])
    o, c0, contact, c1, rot1 = _rolling_step(rng, d_obj, d_pos)
    w = jnp.array([1.0, 1.0, 1.0, 0.0])  # three passive fingers; the fourth is ignored
    c1 = c1.copy()
    c1[3] += 0.01  # the active finger moves freely: it must not enter the fit
    dp, dth = estimation.rolling_motion(jnp.asarray(c0), jnp.tile(jnp.eye(3), (4, 1, 1)), jnp.asarray(contact),
                                        jnp.asarray(c1), jnp.asarray(rot1), w, jnp.asarray(o), 0.03)
    np.testing.assert_allclose(np.asarray(dth), d_obj, atol=ROLL_REL_TOL * np.linalg.norm(d_obj))
    np.testing.assert_allclose(np.asarray(dp), d_pos, atol=ROLL_REL_TOL * np.linalg.norm(d_obj) * ROLL_R_M)


def test_rolling_odometry_sees_the_whole_turn_where_the_tip_centres_see_part():
    """With the tips not turning, the tip centres' rigid motion is R / (R + r) of the
    object's turn (the creep factor k absorbs it in "tips"); the rolling model reads it
    whole, and the filter's prediction follows with k = 0."""
    d_obj = np.array([0.0, 1e-3, 0.0])
    o, c0, contact, _, _ = _rolling_step(np.random.default_rng(1), d_obj, np.zeros(3))
    u = (c0 - o) / np.linalg.norm(c0 - o, axis=1, keepdims=True)
    c1 = c0 + ROLL_R_M * np.cross(d_obj, u)  # the same step, the tips not turning
    eye = jnp.tile(jnp.eye(3), (4, 1, 1))
    valid = jnp.array([True, True, True, False])
    cfg_roll, cfg_tips = load_config().estimator, load_config(overrides=["estimator.odometry=tips"]).estimator
    p = params_of(cfg_roll)
    obs = Observation(in_contact=jnp.ones(4, bool), contact_pos_m=jnp.zeros((4, 3)), contact_normal=jnp.zeros((4, 3)),
                      normal_force_n=jnp.zeros(4), contact_force_n=jnp.zeros((4, 3)),
                      object_pos_m=jnp.asarray(o), object_quat=jnp.array([1.0, 0, 0, 0]),
                      vision_fresh=jnp.asarray(False), joint_pos_rad=jnp.zeros(17))
    s0 = estimation.init(obs, p)
    turned = {}
    for name, cfg in (("rolling", cfg_roll), ("tips", cfg_tips)):
        s = estimation.predict(cfg, p, s0, estimation.OdometryInput(jnp.asarray(c0), eye, jnp.asarray(contact), valid))
        s = estimation.predict(cfg, p, s, estimation.OdometryInput(jnp.asarray(c1), eye, jnp.asarray(contact), valid))
        turned[name] = np.asarray(quat_to_rotvec(s.quat))
    np.testing.assert_allclose(turned["rolling"], d_obj, atol=ROLL_REL_TOL * 1e-3)
    assert turned["tips"][1] == pytest.approx(ROLL_R_M / (ROLL_R_M + TIP_R_M) * d_obj[1], rel=0.01)
