"""The force planner against its analytic properties (force_planner.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_grasp_quality import L

from mjx_regrasp import force_planner
from mjx_regrasp import grasp_quality as gq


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
