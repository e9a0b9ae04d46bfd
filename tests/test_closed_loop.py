"""The controller closed with physics: it holds the sphere through a whole gait cycle with
the paper's noise, meets the paper's error bounds, and C MuJoCo agrees with MJX."""

import ast
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp import controller as controller_mod
from mjx_regrasp import experiments, mujoco_driver
from mjx_regrasp.episode import Episode, metrics
from mjx_regrasp.sensors import observe

BATCH = 2
POSITION_BOUND_M = 1e-3  # the paper: < 0.1 cm
ORIENTATION_BOUND_RAD = 0.01  # the paper: < 0.01 rad
ROTATION_TOL_RAD = np.radians(0.5)  # achieved vs commanded 4 x 5 deg
FORCE_RMS_MAX_N = 0.2  # planned vs true normal force of the passive fingers


@pytest.fixture(scope="module")
def mjx_batch(cfg, scene):
    m, log, _ = experiments.run_batch(cfg, BATCH, scene=scene)
    return m, log


def test_mjx_episodes_hold_rotate_and_meet_the_papers_bounds(cfg, mjx_batch):
    m, log = mjx_batch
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


def test_exploring_finger_keeps_the_touch_force(cfg, mjx_batch):
    from mjx_regrasp import gait

    _, log = mjx_batch
    sel = log["phase"] == gait.EXPLORE
    act = log["active"][sel]
    true_f = np.take_along_axis(log["true_force_n"][sel], act[:, None], 1)[:, 0]
    assert abs(true_f.mean() - cfg.controller.touch_force_n) < 0.05
    # measured 0.90 of explore cycles in contact: at 0.1 N the sliding tip lifts off briefly
    # and the force loop brings it back (the paper's hybrid controller does the same)
    assert (log["in_contact"][sel][np.arange(act.size), act]).mean() > 0.8


def test_c_mujoco_reaches_the_same_outcome(cfg, scene, mjx_batch):
    """The same controller functions driving mujoco.mj_step in a sequential loop."""
    m_mjx, _ = mjx_batch
    final, _ = mujoco_driver.run_episode(Episode(scene, cfg), 0)
    m = metrics(final, cfg)
    assert not bool(m["dropped"]) and not bool(m["diverged"])
    assert float(m["rotation_achieved_rad"]) == pytest.approx(float(m_mjx["rotation_achieved_rad"][0]),
                                                               abs=ROTATION_TOL_RAD)
    assert float(m["position_error_max_m"]) < POSITION_BOUND_M
    assert float(m["orientation_error_max_rad"]) < ORIENTATION_BOUND_RAD
    assert int(m["regrasps_completed"]) == 4


MULTI_CYCLES = 5  # 20 finger visits x 5 deg = 100 deg (the stretch goal: >= 90 deg)
# of each actuator's range, final servo targets vs the initial grasp: the episode ends with
# the thumb's visit, three steps after the ring finger's return (measured 0.23 on the ring
# abduction); riding round with the object instead takes actuators to their limits (1.0)
POSTURE_DRIFT_MAX = 0.3
LIMIT_MARGIN_MIN = 0.05  # of each actuator's range, from either limit, at the end


def test_repositioning_gait_turns_the_sphere_past_90_deg_without_a_drop():
    """Beyond the paper (gait.reposition): in each visit the relaxed finger lifts off and
    returns to its contact direction at release, so over five gait cycles the fingers stay
    in their workspace while the sphere turns 100 deg. C MuJoCo, one episode, the paper's
    noise. (Without it the same episode drops after 6 regrasps at ~34 deg: the fingers ride
    round with the object, scripts/gait_drift.py.)"""
    from mjx_regrasp import scene as scene_mod
    from mjx_regrasp.config import load_config

    cfg = load_config(overrides=[f"gait.cycles={MULTI_CYCLES}", "gait.reposition=true"])
    sc = scene_mod.make_scene(cfg)
    final, _ = mujoco_driver.run_episode(Episode(sc, cfg), 0)
    m = metrics(final, cfg)
    assert not bool(m["dropped"]) and not bool(m["diverged"])
    assert int(m["regrasps_completed"]) == 4 * MULTI_CYCLES
    assert float(m["rotation_achieved_rad"]) > np.radians(90.0)
    assert float(m["position_error_max_m"]) < POSITION_BOUND_M
    lo, hi = np.asarray(sc.kin.ctrl_lower), np.asarray(sc.kin.ctrl_upper)
    z01 = (np.asarray(final.ctrl.local.z) - lo) / (hi - lo)
    assert np.abs(z01 - (sc.ctrl0 - lo) / (hi - lo)).max() < POSTURE_DRIFT_MAX
    assert np.minimum(z01, 1.0 - z01).min() > LIMIT_MARGIN_MIN


def test_controller_step_jit_vmap_consistency(scene, cfg):
    from mjx_regrasp import scene as scene_mod

    ctl = controller_mod.Controller(cfg, scene.kin)
    d = scene_mod.reset(scene)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    obs = jax.vmap(lambda k: observe(scene, d, k))(keys)
    z0 = jnp.asarray(scene.ctrl0)
    carry = jax.vmap(lambda o: ctl.init(z0, o))(obs)
    t = jnp.asarray(cfg.gait.fixed_cycles + cfg.gait.settle_cycles + 3)  # relaxing R
    batched = jax.jit(jax.vmap(lambda c, o: ctl.step(c, o, t, keys[0])))(carry, obs)
    for i in range(3):
        one = jax.jit(lambda c, o: ctl.step(c, o, t, keys[0]))(jax.tree.map(lambda x, i=i: x[i], carry),
                                                                jax.tree.map(lambda x, i=i: x[i], obs))
        np.testing.assert_allclose(np.asarray(batched[1][i]), np.asarray(one[1]), atol=1e-6)
    # different noise, different commands
    assert not np.allclose(np.asarray(batched[1][0]), np.asarray(batched[1][1]))


def test_tracking_noise_does_not_wind_up_the_servo_targets_while_the_object_is_fixed(scene, cfg):
    """In the fixed phase the servo targets follow the force loop alone: a tracked pose that
    jumps by a millimetre every cycle changes nothing, and the reference pose for the
    manipulation is the reading at release (before, eq. 1 integrated the difference between
    the first reading and each later one into the targets of a welded object)."""
    from mjx_regrasp import scene as scene_mod

    ctl = controller_mod.Controller(cfg, scene.kin)
    obs = observe(scene, scene_mod.reset(scene), jax.random.PRNGKey(1))
    step = jax.jit(ctl.step)
    jumps = 1e-3 * jax.random.normal(jax.random.PRNGKey(2), (cfg.gait.fixed_cycles, 3))
    clean = noisy = ctl.init(jnp.asarray(scene.ctrl0), obs)
    for t in range(cfg.gait.fixed_cycles):
        o = obs._replace(object_pos_m=obs.object_pos_m + jumps[t])
        clean, z_clean, _ = step(clean, obs, jnp.asarray(t), jax.random.PRNGKey(0))
        noisy, z_noisy, _ = step(noisy, o, jnp.asarray(t), jax.random.PRNGKey(0))
        np.testing.assert_array_equal(np.asarray(z_noisy), np.asarray(z_clean))
    np.testing.assert_array_equal(np.asarray(noisy.ref_pos_m), np.asarray(o.object_pos_m))
    # released: the next cycle's eq. 1 acts on the error against that reference
    t = jnp.asarray(cfg.gait.fixed_cycles)
    _, z_next, _ = step(noisy, obs._replace(object_pos_m=o.object_pos_m + jnp.array([0.0, 1e-3, 0.0])), t,
                        jax.random.PRNGKey(0))
    assert not np.allclose(np.asarray(z_next), np.asarray(z_noisy))


def test_run_batch_reuses_its_program_for_traced_changes_with_the_same_results():
    """A notebook changing a gain keeps the compiled program; the reused program computes
    exactly what a fresh compile for that gain computes."""
    from mjx_regrasp.config import load_config

    small = ["episode.batch=2", "gait.max_visits=1", "gait.fixed_cycles=10", "gait.settle_cycles=20",
             "gait.relax_cycles=20", "gait.move_cycles=30", "explore.max_cycles=40", "gait.regrip_cycles=20"]
    programs = {}
    m_a, _, _ = experiments.run_batch(load_config(overrides=small), programs=programs)
    soft = load_config(overrides=small + ["controller.kp_pos=0.4"])
    m_b, _, _ = experiments.run_batch(soft, programs=programs)
    assert len(programs) == 1
    m_fresh, _, _ = experiments.run_batch(soft)
    for k in m_b:
        np.testing.assert_array_equal(m_b[k], m_fresh[k], err_msg=k)
    assert not np.array_equal(m_a["orientation_error_max_rad"], m_b["orientation_error_max_rad"])
    from mjx_regrasp.sweep import batch_program_key

    key = batch_program_key(soft, 2)
    assert batch_program_key(load_config(overrides=small + ["gait.move_cycles=31"]), 2) != key  # schedule
    assert batch_program_key(load_config(overrides=small + ["object.mass_kg=0.04"]), 2) != key  # model
    assert batch_program_key(soft, 3) != key  # batch size


CONTROLLER_MODULES = ["controller", "local_controller", "exploration", "force_planner", "grasp_quality",
                      "gait", "kinematics"]


@pytest.mark.parametrize("name", CONTROLLER_MODULES)
def test_controller_modules_never_import_the_simulator(name):
    """The controller sees Observations: no mjx.Data, no object model."""
    src = (Path(controller_mod.__file__).parent / f"{name}.py").read_text()
    imported = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(("." * node.level) + (node.module or ""))
    forbidden = {"mujoco.mjx", ".scene", "scene", ".episode", ".mujoco_driver"}
    assert not (imported & forbidden), imported & forbidden
    if name != "kinematics":  # kinematics reads the hand's MjModel once, at construction
        assert "mujoco" not in imported
