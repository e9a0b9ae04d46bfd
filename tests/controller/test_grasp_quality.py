"""Grasp quality and the force planner against closed-form cases."""

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.controller import grasp_quality as gq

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


def test_stability_of_sets_leaves_each_contact_out():
    pts = jnp.asarray(np.random.default_rng(0).standard_normal((4, 3)) * 0.02)
    sets = np.asarray(gq.stability_of_sets(pts, 0.03))
    for i in range(4):
        mask = jnp.arange(4) != i
        assert sets[i] == pytest.approx(float(gq.stability(pts, mask, 0.03)), rel=1e-5)


def test_relative_stability_is_scale_free_and_the_branch_follows_the_threshold():
    """phi_s of a set scaled by s changes as s^6 at a fixed L, so its ratio to its own value
    at the initial grasp, which the controller follows, does not depend on the grasp's size."""
    pts = jnp.asarray(np.random.default_rng(1).standard_normal((4, 3)) * 0.02)
    moved = pts.at[0].add(jnp.array([0.003, 0.0, 0.0]))
    for scale in (0.6, 1.0, 1.4):
        ratio = gq.stability_of_sets(scale * moved, 0.03) / gq.stability_of_sets(scale * pts, 0.03)
        np.testing.assert_allclose(np.asarray(ratio), np.asarray(gq.stability_of_sets(moved, 0.03)
                                                                  / gq.stability_of_sets(pts, 0.03)), rtol=1e-4)
    assert bool(gq.on_stability_branch(0.8, 0, 0.9)) and not bool(gq.on_stability_branch(0.95, 0, 0.9))
    assert not bool(gq.on_stability_branch(0.1, 1, 0.9)) and bool(gq.on_stability_branch(2.0, 3, 0.9))
