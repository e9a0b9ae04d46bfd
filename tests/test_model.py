"""The scene loads in C MuJoCo and in MJX, has the structure the paper needs, and rejects bad input."""

import dataclasses

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_regrasp import kinematics
from mjx_regrasp import scene as scene_mod
from mjx_regrasp.config import FINGERS, ConfigError, load_config

TIPS = {f"{f}_tip" for f in FINGERS}


def test_loads_in_c_mujoco_and_mjx_jax(scene):
    m = scene.mj_model
    assert m.nu == len(kinematics.HAND_ACTUATORS) == 14
    assert len(kinematics.HAND_JOINTS) == 17
    assert isinstance(scene.model, mjx.Model)
    assert scene.model.nq == m.nq


def test_loads_in_mjx_warp(warp_scene):
    assert isinstance(warp_scene.model, mjx.Model)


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
    cfg = load_config(overrides=["object.radius_m=0.03", "object.mass_kg=0.08", "object.friction=0.7"])
    m = scene_mod.build_mj_model(cfg)
    g = m.geom(scene_mod.OBJECT_GEOM)
    assert g.size[0] == pytest.approx(0.03)
    assert m.body_mass[m.body(scene_mod.OBJECT_BODY).id] == pytest.approx(0.08)
    assert g.friction[0] == pytest.approx(0.7)
    # derived fields follow (compiled per value, not patched)
    assert m.geom_rbound[g.id] == pytest.approx(0.03)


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
    with pytest.raises(ConfigError, match="cannot reach its grasp point"):
        scene_mod.make_scene(cfg)


def test_initial_grasp_touches_the_object_with_the_fingertips_only(scene, cfg):
    """Only the fingertips sense contact: every other link must clear the sphere."""
    gaps = scene_mod.link_clearances(scene.mj_model, scene.qpos0)
    assert len(gaps) >= 8  # proximal and middle links of four fingers, and the palm
    assert min(gaps.values()) >= cfg.grasp.link_clearance_m
    d = scene_mod.mj_reset(scene)
    tips = {scene.mj_model.geom(f"{f}_tip").id for f in FINGERS}
    obj = scene.mj_model.geom("object").id
    pairs = {(c.geom1, c.geom2) for c in d.contact[: d.ncon]}
    assert all(obj in p and (set(p) - {obj}) <= tips for p in pairs) and len(pairs) == 4


def test_a_link_inside_the_object_is_a_config_error():
    # the grasp of earlier commits: the middle finger's middle link 1.4 mm inside the sphere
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


def test_model_stack_batches_only_the_differing_fields(scene):
    """Stacked variants: each built model carries its own object fields, the rest is the
    template; each episode's initial data equals that variant's own reset."""
    other = scene_mod.make_scene(load_config(overrides=["object.radius_m=0.026", "object.mass_kg=0.1",
                                                        "object.friction=0.6"]))
    stack = scene_mod.stack_models([scene, other])
    geom = scene.mj_model.geom(scene_mod.OBJECT_GEOM).id
    body = scene.mj_model.body(scene_mod.OBJECT_BODY).id
    leaves, qpos0, ctrl0 = stack.select([1, 0])
    start = jax.jit(lambda m, q, c: scene_mod.initial_data(scene, m, q, c))
    for lane, sc in enumerate([other, scene]):
        model = stack.build(tuple(v[lane] for v in leaves))
        assert float(model.geom_size[geom, 0]) == pytest.approx(sc.mj_model.geom_size[geom, 0])
        assert float(model.geom_friction[geom, 0]) == pytest.approx(sc.mj_model.geom_friction[geom, 0])
        assert float(model.body_mass[body]) == pytest.approx(sc.mj_model.body_mass[body])
        np.testing.assert_allclose(np.asarray(model.dof_damping), sc.mj_model.dof_damping)  # shared leaf
        d = start(model, qpos0[lane], ctrl0[lane])
        np.testing.assert_allclose(np.asarray(d.xpos), np.asarray(scene_mod.reset(sc).xpos), atol=1e-6)
    assert len(stack.varying) < 20  # object fields and what MuJoCo derives from them, not the hand


def test_models_of_different_structure_are_not_stacked(scene):
    hand_only = dataclasses.replace(scene, model=mjx.put_model(scene_mod.build_hand_model()))
    with pytest.raises(scene_mod.ModelError, match="differs in structure"):
        scene_mod.stack_models([scene, hand_only])
