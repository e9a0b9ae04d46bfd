"""Grasp synthesis (grasp_synthesis.py) for every shape at 3 and 7 cm, and the 6 cm cylinder:
each constraint is checked again on the result by other code (C MuJoCo contacts at reset,
forward kinematics, the controller's own force planner), and where no grasp exists the error
names the constraint and by how much."""

import math

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_regrasp.config import FINGERS, load_config
from mjx_regrasp.controller import force_planner, grasp_quality, kinematics
from mjx_regrasp.world import grasp_synthesis, scene

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


@pytest.fixture(autouse=True)
def searched(monkeypatch):
    """Every grasp here is searched for, not read from the session's grasp folder (conftest)."""
    monkeypatch.setenv("MJX_REGRASP_GRASP_CACHE", "off")

IK_TOL_M = 1e-4  # grasp.ik_tolerance_m's default
ASPECT = {"sphere": (0.5, 0.5, 0.5), "ellipsoid": (0.4, 0.5, 0.425), "capsule": (0.35, 0.35, 0.5),
          "cylinder": (0.4, 0.4, 0.5), "egg": (0.38, 0.38, 0.5)}  # as sweeps/shapes.toml
# measured: the 6 cm cylinder's reachable placements all put the middle finger's links inside
# it (at best -2.79 mm); the 7 cm cylinder's first-pass placements put its joints at their
# limits, and those the second pass reaches put the middle finger's links inside it
NO_GRASP = {("cylinder", 0.06): "brings a link too close", ("cylinder", 0.07): "brings a link too close"}


def _cfg(shape, size_m, *extra):
    half = [round(a * size_m, 5) for a in ASPECT[shape]]
    return load_config(overrides=["sim.impl=mujoco", f"object.shape={shape}", f"object.half_extents_m={half}", *extra])


def _planned_angles_rad(g, make_plan) -> list[tuple[int, float]]:
    """Every three-finger set's planned forces on the grasp (`make_plan(points, inward normals,
    passive)`): (finger, angle of its force from its inward normal) for each passive finger."""
    out = []
    for left_out in range(len(FINGERS)):
        passive = jnp.arange(len(FINGERS)) != left_out
        plan = make_plan(jnp.asarray(g.contacts_palm_m), jnp.asarray(-g.normals_palm), passive)
        out += [(i, math.acos(float(np.clip(np.asarray(plan.direction[i]) @ -g.normals_palm[i], -1, 1))))
                for i in np.flatnonzero(np.asarray(passive))]
    return out


def _centroid_plan(points, normals, passive):
    return force_planner.plan(points, normals, passive, 1.0, 0.1)


# and slippery objects: the 5 cm sphere at friction 0.5 and 0.45 (found in the second pass of
# patterns; at 0.45 only in the third, by the spreads and offsets between the first two passes')
CASES = [*((shape, size_m, 1.0) for shape in sorted(ASPECT) for size_m in (0.03, 0.07)), ("cylinder", 0.06, 1.0),
         ("sphere", 0.05, 0.5), ("sphere", 0.05, 0.45)]


@pytest.mark.parametrize("shape, size_m, friction", CASES)
def test_every_constraint_holds_on_the_synthesised_grasp(shape, size_m, friction):
    cfg = _cfg(shape, size_m, f"object.friction={friction}")
    if (shape, size_m) in NO_GRASP:
        with pytest.raises(grasp_synthesis.GraspError, match=NO_GRASP[shape, size_m]) as e:
            scene.make_scene(cfg)
        assert "object.shape=" in str(e.value) and "mm" in str(e.value) or "range inside" in str(e.value)
        return
    sc = scene.make_scene(cfg)
    g, kin, m, gc = sc.grasp, sc.kin, sc.mj_model, cfg.grasp
    # reach: forward kinematics of the touching targets puts each tip on its point
    tips = np.asarray(kinematics.tip_centres(kin, kinematics.joints_from_ctrl(kin, jnp.asarray(g.z_touch))))
    want = g.contacts_palm_m + (np.asarray(kin.tip_radius_m)[:, None] - grasp_synthesis.TOUCH_DEPTH_M) * g.normals_palm
    assert np.linalg.norm(tips - want, axis=1).max() <= IK_TOL_M
    # margin: every actuator coordinate 5 % inside its range
    lo, hi = np.asarray(kin.ctrl_lower), np.asarray(kin.ctrl_upper)
    frac = (g.z_touch - lo) / (hi - lo)
    assert np.minimum(frac, 1 - frac).min() >= gc.joint_margin
    # clearance, and C MuJoCo at reset: four contacts, fingertip against object, nothing else
    obj = m.geom(scene.OBJECT_GEOM).id
    tip_geoms = {m.geom(f"{f}_tip").id for f in FINGERS}
    gaps = grasp_synthesis.link_clearances(m, sc.qpos0, obj, tip_geoms)
    assert min(gaps.values()) >= gc.link_clearance_m
    d = scene.mj_reset(sc)
    pairs = {tuple(sorted((c.geom1, c.geom2))) for c in d.contact[: d.ncon]}
    assert pairs == {tuple(sorted((obj, t))) for t in tip_geoms}
    # closure: the controller's force planner, every three-finger set, inside the cone fraction
    half_angle = math.atan(cfg.object.friction)
    for i, angle in _planned_angles_rad(g, _centroid_plan):
        assert angle <= gc.cone_fraction * half_angle + 1e-9, (FINGERS[i], math.degrees(angle))
    for left_out in range(len(FINGERS)):
        passive = jnp.arange(len(FINGERS)) != left_out
        sig = float(grasp_quality.sigma_min(jnp.asarray(g.contacts_palm_m), passive, cfg.controller.char_length_m))
        assert sig >= gc.min_sigma
    # the object sits where the grasp says, in the orientation it says
    b = m.body(scene.OBJECT_BODY).id
    pos_palm = sc.index.palm_rot.T @ (d.xpos[b] - sc.index.palm_pos)
    np.testing.assert_allclose(pos_palm, g.object_pos_palm_m, atol=1e-9)


def _carried_margins(g, kin, turns_rad):
    """A synthetic carry: the object turned rigidly about its x axis through `turns_rad` in
    order, the tips following by IK warm-started from the last turn (as the carried fingers
    follow it); the worst tip miss (m) and joint margin (fraction of a range) at each turn."""
    lo, hi = np.asarray(kin.ctrl_lower), np.asarray(kin.ctrl_upper)
    rel, z, out = g.contacts_palm_m - g.object_pos_palm_m, jnp.asarray(g.z_touch), []
    axis = np.zeros(9)
    mujoco.mju_quat2Mat(axis, np.asarray(g.object_quat_palm))
    axis = axis.reshape(3, 3)[:, 0]
    for t in turns_rad:
        q, rot = np.zeros(4), np.zeros(9)
        mujoco.mju_axisAngle2Quat(q, axis, t)
        mujoco.mju_quat2Mat(rot, q)
        rot = rot.reshape(3, 3)
        want = g.object_pos_palm_m + rel @ rot.T + (np.asarray(kin.tip_radius_m)[:, None]
                                                     - grasp_synthesis.TOUCH_DEPTH_M) * (g.normals_palm @ rot.T)
        z = kinematics.solve_tip_positions(kin, jnp.asarray(want), z, 300)
        tips = np.asarray(kinematics.tip_centres(kin, kinematics.joints_from_ctrl(kin, z)))
        frac = (np.asarray(z) - lo) / (hi - lo)
        out.append((float(np.linalg.norm(tips - want, axis=1).max()), float(np.minimum(frac, 1 - frac).min())))
    return out


def test_the_default_grasp_carries_a_turn_of_either_sign_off_the_joint_limits():
    """Where the gait returns the fingers (the default), the 5 cm sphere's grasp carries a
    rigid turn of grasp.carry_rad either way with every joint grasp.joint_margin inside its
    limits; the paper's hand-tuned grasp (the seed) puts the ring finger's knuckle on its
    limit within 8 deg of one sign: what the synthesis now avoids."""
    cfg = _cfg("sphere", 0.05)
    sc = scene.make_scene(cfg)
    carry = cfg.grasp.carry_rad
    ramp = np.linspace(0.0, carry, 8)
    for turns in (ramp, -ramp):
        for miss, margin in _carried_margins(sc.grasp, sc.kin, turns):
            assert miss <= 5e-4 and margin >= cfg.grasp.joint_margin - 1e-3, (turns[-1], miss, margin)
    assert sc.grasp.margins["carry_margin"] >= cfg.grasp.joint_margin
    seed = scene.make_scene(_cfg("sphere", 0.05, "gait.preset=paper"))
    worst = min(margin for turns in (ramp, -ramp) for _, margin in _carried_margins(seed.grasp, seed.kin, turns))
    assert worst < 0.01


def test_synthesis_is_deterministic_and_keeps_the_papers_grasp():
    cfg = _cfg("sphere", 0.05, "gait.preset=paper")
    scene._grasp_cached.cache_clear()
    a = scene.grasp_for(cfg)
    scene._grasp_cached.cache_clear()
    b = scene.grasp_for(cfg)
    np.testing.assert_array_equal(a.z_touch, b.z_touch)
    np.testing.assert_array_equal(a.object_pos_palm_m, b.object_pos_palm_m)
    # the 5 cm sphere keeps the hand-tuned grasp the paper's figures were reproduced with, in the paper's gait
    np.testing.assert_allclose(a.object_pos_palm_m, grasp_synthesis.SEED_CENTRE_M)
    np.testing.assert_allclose(a.azimuth_rad, grasp_synthesis.pattern(grasp_synthesis.SEED_SPREAD_RAD, 0.0))


def test_explicit_grasp_values_are_used_as_given():
    cfg = _cfg("sphere", 0.05, "grasp.object_pos_palm_m=[0.011, -0.041, 0.127]",
               "grasp.azimuth_rad=[3.1, 1.3, 0.05, -1.3]")
    g = scene.grasp_for(cfg)
    np.testing.assert_allclose(g.object_pos_palm_m, [0.011, -0.041, 0.127])
    np.testing.assert_allclose(g.azimuth_rad, [3.1, 1.3, 0.05, -1.3])


def test_an_impossible_closure_names_the_cone():
    # a slippery object: no contact pattern keeps the planned forces inside its cone
    with pytest.raises(grasp_synthesis.GraspError, match=r"no contact pattern holds .* planned forces at \d\.\d\d "
                                                         r"of the friction cone"):
        scene.make_scene(_cfg("sphere", 0.05, "object.friction=0.1"))


def test_closure_is_checked_with_the_force_plan_the_controller_makes():
    """A 5 cm egg at friction 0.5: the centroid plan leans too far off the normals for every
    pattern (refused), the friction plan (controller.force_plan) does not, so with it the
    synthesis finds a grasp, whose friction-plan forces lie inside the cone fraction while
    the centroid plan's would not (checked here by the planner itself)."""
    with pytest.raises(grasp_synthesis.GraspError, match="no contact pattern holds"):
        scene.grasp_for(_cfg("egg", 0.05, "object.friction=0.5"))
    cfg = _cfg("egg", 0.05, "object.friction=0.5", "controller.force_plan=friction")
    g, c = scene.grasp_for(cfg), cfg.controller
    limit = cfg.grasp.cone_fraction * math.atan(cfg.object.friction)
    friction = max(a for _, a in _planned_angles_rad(g, lambda pts, nrm, passive: force_planner.friction_plan(
        pts, nrm, passive, 1.0, 0.1, c.friction_plan_min_share, c.friction_plan_sharpness)))
    centroid = max(a for _, a in _planned_angles_rad(g, _centroid_plan))
    assert friction <= limit + 1e-6 < centroid, (math.degrees(friction), math.degrees(limit), math.degrees(centroid))
    assert g.margins["cone_fraction"] == pytest.approx(friction / math.atan(cfg.object.friction), abs=1e-5)


def test_turns_are_found_for_elongated_objects():
    """A capsule across the grasp plane: the synthesis may turn it about the palm's y axis."""
    g = scene.grasp_for(_cfg("capsule", 0.05))
    q = np.asarray(g.object_quat_palm)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, q)
    assert abs(r.reshape(3, 3)[1, 0]) > 0.999  # the turn axis (object x) stays along palm y
