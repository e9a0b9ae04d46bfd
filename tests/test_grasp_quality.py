"""Grasp quality and the force planner against closed-form cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp import force_planner
from mjx_regrasp import grasp_quality as gq

L = 0.03
REL = 1e-4  # float32 determinants of O(1) 6x6 matrices


def _ring(n, r, z=0.0, phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, z)], -1)


def test_three_symmetric_contacts_closed_form():
    r = 0.02
    pts = jnp.asarray(_ring(3, r) + np.array([0.1, -0.05, 0.2]))  # translation does not matter
    mask = jnp.ones(3, bool)
    rho = r / L
    # G G^T = diag(3 I, sum(|r|^2 I - r r^T) / L^2) = diag(3, 3, 3, 1.5 rho^2, 1.5 rho^2, 3 rho^2)
    assert float(gq.stability(pts, mask, L)) == pytest.approx(27 * (1.5 * rho**2) ** 2 * 3 * rho**2, rel=REL)
    assert float(gq.sigma_min(pts, mask, L)) == pytest.approx(np.sqrt(min(3.0, 1.5 * rho**2)), rel=REL)


def test_collinear_contacts_are_degenerate():
    pts = jnp.asarray(np.array([[0.0, 0, 0], [0.01, 0, 0], [0.03, 0, 0]]))
    mask = jnp.ones(3, bool)
    assert float(gq.stability(pts, mask, L)) == pytest.approx(0.0, abs=1e-6)
    assert float(gq.sigma_min(pts, mask, L)) == pytest.approx(0.0, abs=2e-3)


def test_mask_selects_the_passive_set():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(4, 3)) * 0.02
    mask = jnp.array([True, False, True, True])
    three = gq.stability(jnp.asarray(pts[[0, 2, 3]]), jnp.ones(3, bool), L)
    assert float(gq.stability(jnp.asarray(pts), mask, L)) == pytest.approx(float(three), rel=REL)
    g = gq.grasp_matrix(jnp.asarray(pts), mask, L)
    assert g.shape == (6, 12) and float(jnp.abs(g[:, 3:6]).max()) == 0.0


def test_manipulability_scaling_and_svd():
    rng = np.random.default_rng(1)
    j = rng.normal(size=(3, 5)) * 0.05
    s = np.linalg.svd(j / L, compute_uv=False)
    assert float(gq.manipulability(jnp.asarray(j), L)) == pytest.approx(np.prod(s**2), rel=REL)


def test_objective_modes():
    phi_m, phi_s, thr = jnp.asarray(2.0), jnp.asarray(5.0), 3.0
    assert float(gq.objective(phi_m, phi_s, 0, thr)) == 2.0  # stable enough: manipulability
    assert float(gq.objective(phi_m, jnp.asarray(1.0), 0, thr)) == 1.0  # unstable: stability first
    assert float(gq.objective(phi_m, phi_s, 1, thr, 0.5)) == pytest.approx(3.5)
    assert float(gq.objective(phi_m, phi_s, 2, thr)) == 2.0
    assert float(gq.objective(phi_m, phi_s, 3, thr)) == 5.0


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
