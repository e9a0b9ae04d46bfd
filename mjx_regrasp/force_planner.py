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

from .grasp_quality import centroid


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
