"""The force planner against its analytic properties (force_planner.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_grasp_quality import L

from mjx_regrasp.controller import force_planner
from mjx_regrasp.controller import grasp_quality as gq


@pytest.mark.parametrize("seed", range(5))
def test_force_plan_has_zero_resultant_force_and_moment(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(4, 3)) * 0.03
    normals = rng.normal(size=(4, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    active = seed % 4
    passive = np.arange(4) != active
    p = force_planner.plan(jnp.asarray(pts), jnp.asarray(normals), jnp.asarray(passive), 1.2, 0.1)
    f = np.asarray(p.magnitude_n)[:, None] * np.asarray(p.direction)
    fp = f[passive]
    np.testing.assert_allclose(fp.sum(0), 0.0, atol=1e-5)
    centre = pts[passive].mean(0)
    np.testing.assert_allclose(np.cross(pts[passive] - centre, fp).sum(0), 0.0, atol=1e-7)
    # moment about any other point too (zero resultant force makes it point-independent)
    np.testing.assert_allclose(np.cross(pts[passive] - np.array([0.3, -0.2, 0.1]), fp).sum(0), 0.0, atol=1e-5)
    assert np.asarray(p.magnitude_n)[passive].mean() == pytest.approx(1.2, rel=1e-5)
    assert float(p.magnitude_n[active]) == pytest.approx(0.1)
    np.testing.assert_allclose(np.asarray(p.direction[active]), normals[active], atol=1e-6)


def test_force_plan_and_quality_jit_vmap_consistent():
    rng = np.random.default_rng(9)
    pts = jnp.asarray(rng.normal(size=(6, 4, 3)) * 0.03)
    normals = jnp.asarray(rng.normal(size=(6, 4, 3)))
    passive = jnp.asarray(rng.uniform(size=(6, 4)) > 0.3).at[:, 0].set(True)
    batched = jax.jit(jax.vmap(lambda a, b, c: force_planner.plan(a, b, c, 1.0, 0.1)))(pts, normals, passive)
    q = jax.jit(jax.vmap(lambda a, c: gq.stability(a, c, L)))(pts, passive)
    for i in range(6):
        one = force_planner.plan(pts[i], normals[i], passive[i], 1.0, 0.1)
        np.testing.assert_allclose(np.asarray(batched.magnitude_n[i]), np.asarray(one.magnitude_n), rtol=1e-5)
        assert float(q[i]) == pytest.approx(float(gq.stability(pts[i], passive[i], L)), rel=1e-4, abs=1e-9)


def _one_side_of_a_sphere(radius_m=0.025, arc_deg=118.0):
    """The thumb's visit at 10 deg steps: fore, middle and ring finger on one side of the
    sphere, the fore-ring arc 118 deg (measured, docs/results.md); the thumb opposite."""
    half = np.radians(arc_deg / 2)
    ang = np.array([np.pi, -half, 0.0, half])  # th, ff, mf, rf about the z axis
    p = radius_m * np.stack([np.cos(ang), np.sin(ang), np.zeros(4)], 1)
    p[:, 2] = [0.0, 0.004, 0.0, -0.004]  # a little out of plane
    n_in = -p / np.linalg.norm(p, axis=1, keepdims=True)
    return jnp.asarray(p, jnp.float32), jnp.asarray(n_in, jnp.float32)


def _angles_deg(fp, normals, passive):
    cos = np.sum(np.asarray(fp.direction) * np.asarray(normals), -1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))[np.asarray(passive)]


def test_friction_plan_stays_inside_the_cones_where_the_centroid_plan_leans_out():
    """Three fingers on one side: the centroid plan leans ~40 deg off the normals; the
    friction plan's forces are internal (zero net force and moment) and lean much less,
    each finger keeping at least its configured share of the mean force."""
    p, n = _one_side_of_a_sphere()
    passive = jnp.array([False, True, True, True])
    cen = force_planner.plan(p, n, passive, 2.0, 0.1)
    fr = jax.jit(force_planner.friction_plan)(p, n, passive, 2.0, 0.1, 0.2, 200.0)
    a_cen, a_fr = _angles_deg(cen, n, passive), _angles_deg(fr, n, passive)
    assert a_cen.max() > 35.0  # the weak phase, as measured
    assert a_fr.max() < a_cen.max() - 3.0
    f = np.asarray(fr.direction) * np.asarray(fr.magnitude_n)[:, None]
    f = f[np.asarray(passive)]
    pts = np.asarray(p)[np.asarray(passive)]
    assert np.abs(f.sum(0)).max() < 1e-3  # N: internal forces
    assert np.abs(np.cross(pts - pts.mean(0), f).sum(0)).max() < 1e-4  # N m
    mag = np.asarray(fr.magnitude_n)[np.asarray(passive)]
    assert mag.mean() == pytest.approx(2.0, rel=1e-4) and mag.min() >= 0.5 * 0.2 * 2.0  # a soft floor (a penalty)


def test_friction_plan_is_the_centroid_plan_without_three_passive_contacts():
    p, n = _one_side_of_a_sphere()
    for passive in (jnp.ones(4, bool), jnp.array([False, False, True, True])):
        cen = force_planner.plan(p, n, passive, 2.0, 0.1)
        fr = force_planner.friction_plan(p, n, passive, 2.0, 0.1, 0.2, 200.0)
        np.testing.assert_allclose(np.asarray(fr.direction), np.asarray(cen.direction), atol=1e-6)
        np.testing.assert_allclose(np.asarray(fr.magnitude_n), np.asarray(cen.magnitude_n), atol=1e-6)
