"""The simulated world (scene.py): the model in C MuJoCo and MJX-JAX, the initial grasp and
its link clearance, clear errors for bad model files, and MJX-JAX physics against C MuJoCo
(float64 and float32) with named tolerances. MJX-Warp's are tests/backends/test_warp.py."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from presets import mj_held_rollout

from mjx_regrasp.config import FINGERS, ConfigError, load_config
from mjx_regrasp.controller import kinematics
from mjx_regrasp.world import grasp_synthesis
from mjx_regrasp.world import scene as scene_mod

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

TIPS = {f"{f}_tip" for f in FINGERS}


def test_loads_in_c_mujoco_and_mjx_jax(scene):
    m = scene.mj_model
    assert m.nu == len(kinematics.HAND_ACTUATORS) == 14
    assert len(kinematics.HAND_JOINTS) == 17
    assert isinstance(scene.model, mjx.Model)
    assert scene.model.nq == m.nq


def test_collision_is_primitives_only_and_hand_touches_only_the_object(scene):
    m = scene.mj_model
    obj = m.geom(scene_mod.OBJECT_GEOM).id
    colliding = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    allowed = {int(t) for t in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX)}
    assert all(int(m.geom_type[g]) in allowed for g in colliding)
    for i in colliding:
        for j in colliding:
            if i < j:
                can = (m.geom_contype[i] & m.geom_conaffinity[j]) or (m.geom_contype[j] & m.geom_conaffinity[i])
                assert bool(can) == (obj in (i, j)), (m.geom(i).name, m.geom(j).name)
    assert m.npair == 0
    for f in FINGERS:  # 1 cm spherical tactile tips with torsional friction
        g = m.geom(f"{f}_tip")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and g.size[0] == pytest.approx(0.01)
        assert m.geom_condim[g.id] == 4


def test_object_parameters_come_from_config():
    cfg = load_config(overrides=["object.half_extents_m=[0.03, 0.03, 0.03]", "object.mass_kg=0.08",
                                 "object.friction=0.7"])
    m = scene_mod.build_mj_model(cfg)
    g = m.geom(scene_mod.OBJECT_GEOM)
    assert g.size[0] == pytest.approx(0.03)
    assert m.body_mass[m.body(scene_mod.OBJECT_BODY).id] == pytest.approx(0.08)
    assert g.friction[0] == pytest.approx(0.7)
    # derived fields follow (compiled per value, not patched)
    assert m.geom_rbound[g.id] == pytest.approx(0.03)



def test_contacts_take_the_objects_friction():
    """MuJoCo takes the larger of two frictions unless a geom has priority: the fingertips'
    mu = 1 must not override a more slippery object's own value."""
    sc = scene_mod.make_scene(load_config(overrides=["sim.impl=mujoco", "object.friction=0.8"]))
    d = scene_mod.mj_reset(sc)
    assert d.ncon == 4
    np.testing.assert_allclose(d.contact.friction[: d.ncon, 0], 0.8)


def test_grasp_solution_touches_the_configured_sphere(scene, cfg):
    d = scene_mod.mj_reset(scene)
    m = scene.mj_model
    centre = d.xpos[scene.index.object_body]
    for f in FINGERS:
        tip = d.site_xpos[m.site(f"{f}_tip_centre").id]
        gap = np.linalg.norm(tip - centre) - cfg.object.radius_m - 0.01
        assert -5e-4 < gap < 0.0, (f, gap)  # just inside the surface: every contact exists
    assert (d.sensordata[scene.index.touch_adr] > 0).all()


def test_actuators_cover_the_coupled_joints(scene):
    m = scene.mj_model
    for f in ("ff", "mf", "rf"):
        a = m.actuator(f"A_{f.upper()}J0")
        assert a.trntype[0] == mujoco.mjtTrn.mjTRN_TENDON
    # critically damped position servos: bias = -kp q - kv qdot with kv > 0
    assert (m.actuator_biasprm[:, 1] == -m.actuator_gainprm[:, 0]).all()
    assert (m.actuator_biasprm[:, 2] < 0).all()


def test_missing_model_file_is_a_clear_error(tmp_path, cfg):
    with pytest.raises(scene_mod.ModelError, match="does not exist"):
        scene_mod.build_mj_model(cfg, tmp_path / "missing.xml")


def test_invalid_model_file_is_a_clear_error(tmp_path, cfg):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(scene_mod.ModelError, match="not valid MJCF"):
        scene_mod.build_mj_model(cfg, bad)
    no_object = tmp_path / "empty.xml"
    no_object.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(scene_mod.ModelError, match="lacks"):
        scene_mod.build_mj_model(cfg, no_object)


def test_unreachable_grasp_is_a_config_error():
    cfg = load_config(overrides=["grasp.object_pos_palm_m=[0.0, -0.15, 0.2]"])
    with pytest.raises(ConfigError, match=r"lets every fingertip reach its point: at best finger \w+ misses by"):
        scene_mod.make_scene(cfg)


def test_initial_grasp_touches_the_object_with_the_fingertips_only(scene, cfg):
    """Only the fingertips sense contact: every other link must clear the sphere."""
    m = scene.mj_model
    tips = {m.geom(f"{f}_tip").id for f in FINGERS}
    gaps = grasp_synthesis.link_clearances(m, scene.qpos0, m.geom("object").id, tips)
    assert len(gaps) >= 8  # proximal and middle links of four fingers, and the palm
    assert min(gaps.values()) >= cfg.grasp.link_clearance_m
    d = scene_mod.mj_reset(scene)
    tips = {scene.mj_model.geom(f"{f}_tip").id for f in FINGERS}
    obj = scene.mj_model.geom("object").id
    pairs = {(c.geom1, c.geom2) for c in d.contact[: d.ncon]}
    assert all(obj in p and (set(p) - {obj}) <= tips for p in pairs) and len(pairs) == 4


def test_a_link_inside_the_object_is_a_config_error():
    # a placement whose middle finger's middle link is 1.4 mm inside the sphere
    with pytest.raises(ConfigError, match=r"link mf_middle .* -1\.4\d mm .*grasp.link_clearance_m"):
        scene_mod.make_scene(load_config(overrides=["grasp.object_pos_palm_m=[0.01, -0.045, 0.13]"]))


def test_missing_warp_gives_install_hint(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_warp(name, *a, **k):
        if name == "warp":
            raise ImportError("no warp")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_warp)
    with pytest.raises(scene_mod.ModelError, match="pip install"):
        scene_mod.make_scene(load_config(overrides=["sim.impl=warp"]))


CYCLES = 30  # 150 physics steps of 2 ms: the float64 comparison
# the float32 comparison and the hold tests: a tiny episode's cycles (presets.TINY), 10 of them
# welded, on bench's batch (tests/study/test_bench.py): the program of bench's physics ceiling
TINY_CYCLES, WELDED, BATCH = 110, 10, 2


QPOS_TOL_X64 = 1e-5  # same algorithms in float64: agreement to solver tolerance


SENSOR_TOL_X64_N = 1e-3


QPOS_TOL_F32 = 2e-3  # float32 constraint solve on stiff contacts: joints and the object's position, measured
# 7e-5 and 3e-6 over 550 steps
QUAT_TOL_F32 = 5e-3  # the object's quaternion: its turn about the grasp axis is held by friction alone and
# drifts apart in float32, measured 2.1e-3 over 550 steps (5e-4 over 300)


SENSOR_TOL_F32_N = 0.02  # after release; measured 3e-3 N


@functools.cache
def _program(scene):
    return scene_mod.open_loop_program(scene)


def _run(scene, cycles, fixed_cycles, batch=BATCH, d=None):
    zs, fixed = scene_mod.held_targets(scene, cycles, fixed_cycles)
    return _program(scene)(scene_mod.reset(scene, batch) if d is None else d, zs, fixed)


def test_mjx_jax_matches_c_mujoco_in_float64(scene64):
    """One episode, no vmap: the float64 program is this test's alone, and unbatched it
    compiles faster. It starts from the welded grasp's state without a forward pass (each
    step computes everything from the state; a float64 mjx.forward compile is this test's
    alone too)."""
    with jax.enable_x64(True):
        zs, fixed = scene_mod.held_targets(scene64, CYCLES, CYCLES)
        d0 = scene_mod.welded_grasp(scene64)
        like = jax.eval_shape(mjx.forward, scene64.model, d0)  # the state's types after a step (int64 indices)
        d0 = jax.tree.map(lambda x, t: jnp.asarray(x, t.dtype), d0, like)
        d = jax.jit(functools.partial(scene_mod.open_loop, scene64))(d0, zs, fixed)
        ref = mj_held_rollout(scene64, CYCLES)
        np.testing.assert_allclose(np.asarray(d.qpos), ref.qpos, atol=QPOS_TOL_X64)
        np.testing.assert_allclose(np.asarray(d.sensordata), ref.sensordata, atol=SENSOR_TOL_X64_N)


def test_mjx_jax_float32_stays_close_to_c_mujoco(scene):
    """10 cycles welded, then released to the end of a tiny episode (bench's ceiling, the same
    program). While the object is welded the contact forces are statically indeterminate
    (weld + four contacts), so float32 and float64 solves pick different (equally valid)
    distributions, up to 1 N apart; the float64 test above checks that phase. Released, the
    forces are determined and float32 agrees to ~3e-3 N."""
    d = _run(scene, TINY_CYCLES, WELDED)
    ref = mj_held_rollout(scene, TINY_CYCLES, fixed_cycles=WELDED)
    quat = scene.index.object_qpos[3:]
    rest = np.setdiff1d(np.arange(scene.mj_model.nq), quat)
    for lane in range(BATCH):
        q = np.asarray(d.qpos[lane])
        np.testing.assert_allclose(q[rest], ref.qpos[rest], atol=QPOS_TOL_F32)
        np.testing.assert_allclose(q[quat], ref.qpos[quat], atol=QUAT_TOL_F32)
        np.testing.assert_allclose(np.asarray(d.sensordata[lane]), ref.sensordata, atol=SENSOR_TOL_F32_N)


def _object_world(scene, d):
    return np.asarray(d.xpos)[..., scene.index.object_body, :]


def test_object_stays_put_while_fixed_and_is_held_after_release(scene):
    """Welded, then released: fingertips alone carry the sphere (no palm under it)."""
    start = _object_world(scene, scene_mod.reset(scene))
    d_fixed = _run(scene, TINY_CYCLES, TINY_CYCLES)
    assert np.linalg.norm(_object_world(scene, d_fixed)[0] - start) < 1e-3  # soft weld: ~0.4 mm
    d_rel = _run(scene, TINY_CYCLES, 0, d=d_fixed)
    assert np.linalg.norm(_object_world(scene, d_rel)[0] - start) < 5e-3  # slow slip, no drop
    found = np.asarray(d_rel.sensordata[0, scene.index.touch_adr])
    assert (found > 0).all()


def test_object_falls_once_released_with_fingers_opened(scene):
    d0 = scene_mod.reset(scene, BATCH)
    start = _object_world(scene, d0)[0]
    kin = scene.kin
    open_z = jnp.where(jnp.asarray(kin.ctrl_lower) < 0, 0.0, kin.ctrl_lower)  # J3 = J2 = J1 = 0: fingers straight
    zs = jnp.concatenate([jnp.tile(jnp.asarray(scene.ctrl0), (WELDED, 1)), jnp.tile(open_z, (TINY_CYCLES - WELDED, 1))])
    d = _program(scene)(d0, zs, jnp.arange(TINY_CYCLES) < WELDED)
    fall = start[2] - _object_world(scene, d)[0, 2]
    t = (TINY_CYCLES - WELDED) * scene.cfg.sim.control_dt_s
    assert fall > 0.25 * 9.81 * t**2  # at least half of free fall from rest
    assert (np.asarray(d.sensordata[0, scene.index.touch_adr]) == 0).all()


@pytest.mark.parametrize("batch", [3])
def test_batched_reset_is_identical_per_episode(scene, batch):
    d = scene_mod.reset(scene, batch)
    single = scene_mod.reset(scene)
    for i in range(batch):
        np.testing.assert_array_equal(np.asarray(d.qpos[i]), np.asarray(single.qpos))
