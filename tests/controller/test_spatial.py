"""Small spatial helpers (spatial.py): normalising and norm-limiting along the last axis, the
cross-product matrix."""

import jax.numpy as jnp
import numpy as np

from mjx_regrasp.controller.spatial import clip_norm, skew, unit


def test_unit_and_clip_norm_act_along_the_last_axis():
    v = jnp.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]])
    np.testing.assert_allclose(unit(v), [[0.6, 0.8, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], atol=1e-6)
    c = clip_norm(v, 0.5)
    np.testing.assert_allclose(c[0], [0.3, 0.4, 0.0], atol=1e-6)  # scaled to the limit, same direction
    np.testing.assert_array_equal(c[1:], v[1:])  # zero and short vectors pass unchanged


def test_skew_is_the_cross_product_matrix_over_leading_axes():
    rng = np.random.default_rng(0)
    v, u = rng.standard_normal((2, 5, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", np.asarray(skew(jnp.asarray(v))), u), np.cross(v, u),
                               atol=1e-6)
