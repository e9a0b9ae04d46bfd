"""The controller closed with the physics over a whole gait cycle: episodes hold the sphere
with the paper's noise and meet the paper's error bounds, on C MuJoCo (the CPU default).
The MJX backends' closed loop is held to C MuJoCo's episode by episode in
tests/backends/test_sweep_backends.py; MJX's batching (an episode's values depend on its
index alone) in tests/world/test_rollout.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from presets import FORCE_RMS_MAX_N, ORIENTATION_BOUND_RAD, POSITION_BOUND_M, ROTATION_TOL_RAD, SHARED_VISITS

from mjx_regrasp.config import load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.spatial import quat_from_rotvec, quat_mul
from mjx_regrasp.study import experiments
from mjx_regrasp.world.episode import rotation_about_x

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


@pytest.fixture(scope="module")
def paper_batch(programs):
    """Two episodes of the paper's setup (its gait, one gait cycle, its tactile and force
    noise) with their logs, on C MuJoCo: (config, metrics, log)."""
    cfg = load_config(overrides=["sim.impl=mujoco", "gait.preset=paper"])
    m, log, _ = experiments.run_batch(cfg, 2, programs=programs)
    return cfg, m, log


def test_episodes_hold_rotate_and_meet_the_papers_bounds(paper_batch):
    cfg, m, log = paper_batch
    assert not m["dropped"].any() and not m["diverged"].any()
    target = 4 * cfg.gait.rotation_step_rad
    np.testing.assert_allclose(m["rotation_achieved_rad"], target, atol=ROTATION_TOL_RAD)
    assert (m["position_error_max_m"] < POSITION_BOUND_M).all()
    assert (m["orientation_error_max_rad"] < ORIENTATION_BOUND_RAD).all()
    assert (m["force_error_rms_n"] < FORCE_RMS_MAX_N).all()
    assert (m["regrasps_completed"] == 4).all()
    assert m["meets_bounds"].all()
    # the noise really is there: measured forces scatter around the true ones by ~0.1 N
    resid = log["measured_force_n"] - log["true_force_n"]
    on = log["in_contact"]
    assert 0.07 < resid[on].std() < 0.13


def test_exploring_finger_keeps_the_touch_force(paper_batch):
    cfg, _, log = paper_batch
    sel = log["phase"] == gait.EXPLORE
    act = log["active"][sel]
    true_f = np.take_along_axis(log["true_force_n"][sel], act[:, None], 1)[:, 0]
    assert abs(true_f.mean() - cfg.controller.touch_force_n) < 0.05
    # measured 0.90 of explore cycles in contact: at 0.1 N the sliding tip lifts off briefly
    # and the force loop brings it back (the paper's hybrid controller does the same)
    assert (log["in_contact"][sel][np.arange(act.size), act]).mean() > 0.8


def test_both_branches_of_the_hierarchy_occur_in_a_default_gait_cycle(paper_batch):
    """explore.stability_threshold (relative phi_s) is chosen so that the hierarchical
    objective follows phi_s on some exploring cycles and phi_m on others."""
    _, m, log = paper_batch
    frac = m["stability_branch_fraction"]
    assert 0.0 < frac.mean() < 1.0
    sel = log["phase"] == gait.EXPLORE
    assert log["stability_branch"][sel].any() and not log["stability_branch"][sel].all()


def test_the_estimate_is_scored_against_the_truth(paper_batch):
    """The estimator's error is reported (exact vision at the defaults: it follows the frames
    closely) and the pose error stays the truth's against the commanded motion."""
    _, m, _ = paper_batch
    assert (m["estimate_pos_error_max_m"] > 0).all() and (m["estimate_rot_error_max_rad"] > 0).all()
    assert (m["estimate_rot_error_rms_rad"] <= m["estimate_rot_error_max_rad"]).all()
    assert (m["estimate_rot_error_max_rad"] < ORIENTATION_BOUND_RAD / 2).all()


def test_rotation_about_x_unwraps_past_two_pi():
    """rotation_achieved_rad sums the per-cycle turn about the object's own x axis, so a turn
    of 7.5 rad reads 7.5 (a rotation vector of the total would wrap at pi)."""
    q0 = quat_from_rotvec(jnp.array([0.3, -0.2, 0.1]))
    steps = 150
    qs = jax.vmap(lambda i: quat_mul(q0, quat_from_rotvec(jnp.array([0.05, 0.0, 0.0]) * i)))(jnp.arange(steps + 1))
    total = jax.vmap(rotation_about_x)(qs[:-1], qs[1:]).sum()
    assert abs(float(total) - 7.5) < 1e-3
    assert abs(float(rotation_about_x(qs[0], qs[-1]))) < np.pi  # the wrapped reading


def test_an_episode_with_vision_grade_pose_noise_holds(programs):
    """1 mm / 0.01 rad white noise on every vision frame (per axis), the paper's tactile and
    force noise, a whole gait cycle of the paper's gait (paper_batch's program: the noise is
    traced): with the estimator the hand holds the sphere within both of the paper's bounds
    (without it, the same noise drops 98.6 % of one-visit episodes; over a whole gait cycle
    63/64 episodes meet both, docs/results.md; these two: 0.0069 rad, 0.25-0.29 mm).
    On C MuJoCo (the CPU default; the estimator and controller are the same program on MJX)."""
    cfg = load_config(overrides=["sim.impl=mujoco", "gait.preset=paper",
                                 "noise.object_pos_std_m=0.001", "noise.object_rot_std_rad=0.01"])
    m, _, _ = experiments.run_batch(cfg, 2, programs=programs)
    assert not m["dropped"].any()
    assert (m["position_error_max_m"] < POSITION_BOUND_M).all()
    assert (m["orientation_error_max_rad"] < ORIENTATION_BOUND_RAD).all()
    assert m["meets_bounds"].all()
    assert (m["estimate_rot_error_rms_rad"] < 0.006).all() and (m["estimate_pos_error_rms_m"] < 0.5e-3).all()


def test_a_mirrored_task_gives_a_mirrored_result(programs):
    """The default gait turns the object either way: two finger visits (the thumb's, which
    turns it half a step, and the fore finger's, which turns it 7/6 of a step) of +5 deg and of
    -5 deg steps, the step traced (one compiled program for both), the same noise draws. Both
    directions hold and meet the paper's bounds, and the achieved turns mirror each other
    within presets.ROTATION_TOL_RAD (measured worst orientation errors: 0.0058-0.0073 rad at
    +5 deg, 0.0069-0.0073 rad at -5 deg; with one step a visit and the paper's hand-tuned grasp,
    grasp.carry_rad = 0, -5 deg missed the bound at 0.0145-0.0151 rad and turned 6 mrad short:
    its ring finger's knuckle nears its limit carrying that sign). On C MuJoCo (the CPU default)."""
    out = {}
    for sign in (1, -1):
        cfg = load_config(overrides=["sim.impl=mujoco", f"gait.max_visits={SHARED_VISITS}",
                                     f"gait.rotation_step_rad={sign * np.radians(5.0)}"])
        out[sign], _, _ = experiments.run_batch(cfg, 2, programs=programs)
    for m in out.values():
        assert not m["dropped"].any()
        assert (m["position_error_max_m"] < POSITION_BOUND_M).all()
        assert (m["orientation_error_max_rad"] < ORIENTATION_BOUND_RAD).all()
        assert m["meets_bounds"].all()
    np.testing.assert_allclose(out[-1]["rotation_achieved_rad"], -out[1]["rotation_achieved_rad"],
                               atol=ROTATION_TOL_RAD)
    shares = gait.step_shares(load_config().gait)[:SHARED_VISITS]  # the thumb's half a step, the fore finger's 7/6
    np.testing.assert_allclose(np.abs(out[1]["rotation_achieved_rad"]), sum(shares) * np.radians(5.0),
                               atol=ROTATION_TOL_RAD)
    # the worst orientation error of each direction within a quarter of the bound of the other's
    np.testing.assert_allclose(out[-1]["orientation_error_max_rad"], out[1]["orientation_error_max_rad"],
                               atol=ORIENTATION_BOUND_RAD / 4)


def test_the_grip_rises_for_a_heavy_object_and_holds_it_where_the_constant_grip_lets_go(programs):
    """A 200 g sphere (four times the paper's) through the thumb's and the fore finger's
    visits: the fingertips' summed forces read its weight (about 2 N), the passive fingers' grip
    rises towards 4 N and the hand holds it; at the paper's constant 2 N grip
    (gait.load_grip_max_n = 0, the same program: it is traced) it slides out in the thumb's
    visit (measured over one gait cycle: 32/32 held against 0/32, docs/results.md). On C MuJoCo."""
    base = ["sim.impl=mujoco", f"gait.max_visits={SHARED_VISITS}", "object.mass_kg=0.2"]
    out = {}
    for ceiling in (None, 0.0):
        cfg = load_config(overrides=base + ([] if ceiling is None else [f"gait.load_grip_max_n={ceiling}"]))
        out[ceiling] = experiments.run_batch(cfg, 2, programs=programs)[:2]
    (m, log), (m0, log0) = out[None], out[0.0]
    assert not m["dropped"].any() and m0["dropped"].all()
    move = (log["phase"] == gait.MOVE) & (log["active"] == 0)  # the thumb's MOVE: three fingers hold
    grip = log["planned_force_n"][..., 1:][move].mean()  # the passive fingers' mean: the grip
    d = load_config(overrides=base)
    want = min(d.controller.grip_per_load * 0.2 * 9.81, d.gait.load_grip_max_n)  # the weight is the load
    assert grip == pytest.approx(want, rel=0.1) and want > 1.5 * d.controller.grip_force_n
    np.testing.assert_allclose(log0["planned_force_n"][..., 1:][move].mean(), d.controller.grip_force_n, rtol=0.02)
