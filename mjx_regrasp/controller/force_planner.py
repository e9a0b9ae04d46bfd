"""Force planner (paper, section III-B): forces through the centroid of the passive contacts.

Directions d_i = (p_bar - p_i)/|p_bar - p_i| all meet at p_bar, so the resultant moment
about p_bar is zero; magnitudes lambda_i = k |p_bar - p_i| make the resultant force zero,
since sum(p_bar - p_i) = 0 for any number of contacts. k scales the mean passive force to
the grip force. The active (exploring) finger is left out of the plan and pushes with the
small touch force along its own contact normal. Gravity is left to friction.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.controller.grasp_quality import centroid


class ForcePlan(NamedTuple):
    direction: jax.Array  # (4, 3) unit force directions on the object, palm frame
    magnitude_n: jax.Array  # (4,)
    centroid_m: jax.Array  # (3,)


def plan(points: jax.Array, normals: jax.Array, passive: jax.Array, grip_force_n, touch_force_n) -> ForcePlan:
    p_bar = centroid(points, passive)
    arm = p_bar - points
    dist = jnp.linalg.norm(arm, axis=-1)
    d_passive = arm / jnp.maximum(dist, 1e-9)[:, None]
    w = passive.astype(points.dtype)
    k = grip_force_n * w.sum() / jnp.maximum((w * dist).sum(), 1e-9)
    direction = jnp.where(passive[:, None], d_passive, normals)
    magnitude = jnp.where(passive, k * dist, touch_force_n)
    return ForcePlan(direction=direction, magnitude_n=magnitude, centroid_m=p_bar)


def _sphere_directions(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (a Fibonacci sphere): the candidate pair weights."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z**2)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1).astype(np.float32)


CANDIDATES = _sphere_directions(1024)  # (K, 3): weights of the three pair squeezes


def friction_plan(points: jax.Array, normals: jax.Array, passive: jax.Array, grip_force_n, touch_force_n,
                  min_share, sharpness) -> ForcePlan:
    """Internal forces of three passive contacts that stay furthest inside their friction
    cones (beyond the paper: its centroid plan can lean 42 deg off the normals when three
    fingers on one side hold the object, docs/results.md).

    Three forces in equilibrium are the three pair squeezes f_i = sum_j lambda_ij e_ij
    (e_ij the unit vector from contact i to j): every weighting has zero net force and
    moment. Over K candidate weightings, each scores the smallest cosine between a passive
    force and its contact normal, less a penalty where a finger's share of the mean force
    falls below `min_share` (it would barely touch); the plan is the softmax(sharpness x
    score) mean of the candidates, so it moves smoothly with the (noisy) contact estimate.
    With other than three passive contacts it is the centroid plan."""
    centroid_plan = plan(points, normals, passive, grip_force_n, touch_force_n)
    idx = jnp.argsort(~passive, stable=True)[:3]  # the passive fingers (when there are three)
    a, b, c = idx[0], idx[1], idx[2]
    pairs = ((a, b), (a, c), (b, c))
    n_f = points.shape[0]
    basis = []
    for i, j in pairs:
        d = points[j] - points[i]
        e = d / jnp.maximum(jnp.linalg.norm(d), 1e-9)
        basis.append(jnp.zeros((n_f, 3), points.dtype).at[i].add(e).at[j].add(-e))
    basis = jnp.stack(basis)  # (3 pairs, fingers, 3)
    forces = jnp.einsum("kp,pfi->kfi", jnp.asarray(CANDIDATES, points.dtype), basis)  # (K, fingers, 3)
    mag = jnp.linalg.norm(forces, axis=-1)
    cos = jnp.einsum("kfi,fi->kf", forces, normals) / jnp.maximum(mag, 1e-12)
    mean = (mag * passive).sum(-1, keepdims=True) / 3.0
    share = mag / jnp.maximum(mean, 1e-12)
    score = jnp.min(jnp.where(passive, cos - jnp.maximum(min_share - share, 0.0), jnp.inf), axis=-1)
    w = jax.nn.softmax(sharpness * score)
    f = jnp.einsum("k,kfi->fi", w, forces)
    f_mag = jnp.linalg.norm(f, axis=-1)
    scale = grip_force_n / jnp.maximum((f_mag * passive).sum() / 3.0, 1e-12)
    direction = jnp.where(passive[:, None], f / jnp.maximum(f_mag, 1e-12)[:, None], normals)
    magnitude = jnp.where(passive, jnp.maximum(scale * f_mag, touch_force_n), touch_force_n)
    three = passive.sum() == 3
    return ForcePlan(direction=jnp.where(three, direction, centroid_plan.direction),
                     magnitude_n=jnp.where(three, magnitude, centroid_plan.magnitude_n),
                     centroid_m=centroid_plan.centroid_m)
