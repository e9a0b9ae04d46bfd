"""Grasp quality (paper, section IV-A) from contact points and finger Jacobians only.

Point contacts with friction: G_i = [I3; [r_i]x / L] (6 x 3) with r_i = p_i - p_bar about
the centroid of the set, torque rows divided by a characteristic length L so the
measure is unit-consistent (force and torque/L are both newtons). Then
    phi_s = det(G G^T)         (grasp stability: wrench-space volume)
    sigma_min(G)               (worst-case stability)
    phi_m = det(J J^T) / L^6   (manipulability of the active finger, J its 3 x k Jacobian)
L is a property of the hand's grasp scale (config), never the object's size.

The controller follows phi_s normalised by its value for the same three-finger set at the
initial grasp (controller.Controller.quality): a ratio, so `explore.stability_threshold`
("keep this fraction of the set's initial stability") means the same for any object or
grasp size, where det(G G^T) itself scales as (size / L)^6.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_regrasp.controller.spatial import skew

OBJECTIVES = ("hierarchical", "superposition", "manipulability", "stability")


def centroid(points: jax.Array, mask: jax.Array) -> jax.Array:
    w = mask.astype(points.dtype)
    return (w[:, None] * points).sum(0) / jnp.maximum(w.sum(), 1.0)


def grasp_matrix(points: jax.Array, mask: jax.Array, char_length_m) -> jax.Array:
    """(6, 3n) grasp matrix of the masked contacts (columns of others are zero)."""
    r = points - centroid(points, mask)
    blocks = jnp.concatenate([jnp.broadcast_to(jnp.eye(3), r.shape[:-1] + (3, 3)), skew(r) / char_length_m], -2)
    blocks = blocks * mask[:, None, None].astype(points.dtype)  # (n, 6, 3)
    return jnp.concatenate(list(blocks), axis=-1) if blocks.shape[0] else jnp.zeros((6, 0))


def stability(points: jax.Array, mask: jax.Array, char_length_m) -> jax.Array:
    g = grasp_matrix(points, mask, char_length_m)
    return jnp.linalg.det(g @ g.T)


def stability_of_sets(points: jax.Array, char_length_m) -> jax.Array:
    """(n,) phi_s of every set that leaves one contact out (set i: all but contact i)."""
    n = points.shape[0]
    masks = ~jnp.eye(n, dtype=bool)
    return jax.vmap(lambda m: stability(points, m, char_length_m))(masks)


def sigma_min(points: jax.Array, mask: jax.Array, char_length_m) -> jax.Array:
    g = grasp_matrix(points, mask, char_length_m)
    eig = jnp.linalg.eigvalsh(g @ g.T)
    return jnp.sqrt(jnp.maximum(eig[0], 0.0))


def manipulability(jac: jax.Array, char_length_m) -> jax.Array:
    """det(J J^T) / L^6 for a 3 x k position Jacobian (m/rad)."""
    j = jac / char_length_m
    return jnp.linalg.det(j @ j.T)


def on_stability_branch(phi_s, mode_id, threshold):
    """Whether the objective follows phi_s this cycle: the hierarchical objective below its
    threshold, or the phi_s-only objective."""
    return ((mode_id == 0) & (phi_s < threshold)) | (mode_id == 3)


def objective(phi_m, phi_s, mode_id, threshold, weight_m=0.5):
    """The explored objective: 0 hierarchical (phi_m while phi_s >= threshold, else phi_s),
    1 superposition (w phi_m + (1 - w) phi_s), 2 phi_m only, 3 phi_s only.
    `mode_id` is an array so sweeps can vmap over the objective."""
    hier = jnp.where(phi_s >= threshold, phi_m, phi_s)
    sup = weight_m * phi_m + (1.0 - weight_m) * phi_s
    return jnp.select([mode_id == 0, mode_id == 1, mode_id == 2], [hier, sup, phi_m], phi_s)
