"""Rotations and rigid transforms in JAX (quaternions w, x, y, z, as MuJoCo)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def unit(v: jax.Array, eps: float = 1e-9) -> jax.Array:
    """v / |v| along the last axis (a zero vector stays zero)."""
    return v / jnp.maximum(jnp.linalg.norm(v, axis=-1, keepdims=True), eps)


def clip_norm(v: jax.Array, limit) -> jax.Array:
    """v scaled down, along the last axis, to a norm of at most `limit` (a step or speed limit)."""
    norm = jnp.linalg.norm(v, axis=-1, keepdims=True)
    return v * jnp.minimum(1.0, limit / jnp.maximum(norm, 1e-12))


def skew(v: jax.Array) -> jax.Array:
    """[v]_x (..., 3, 3): skew(v) @ u = cross(v, u)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2)


def quat_to_mat(q: jax.Array) -> jax.Array:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: jax.Array) -> jax.Array:
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], q.dtype)


def quat_from_rotvec(v: jax.Array) -> jax.Array:
    """Unit quaternion of the rotation vector v (axis * angle, rad); safe at 0."""
    angle = jnp.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0
    scale = jnp.where(angle > 1e-12, jnp.sin(half) / jnp.where(angle > 1e-12, angle, 1.0), 0.5)
    return jnp.concatenate([jnp.cos(half), v * scale], -1)


def quat_to_rotvec(q: jax.Array) -> jax.Array:
    """Rotation vector (rad) of a unit quaternion, shortest way round."""
    q = jnp.where(q[..., :1] < 0, -q, q)
    vn = jnp.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * jnp.arctan2(vn, q[..., :1])
    scale = jnp.where(vn > 1e-12, angle / jnp.where(vn > 1e-12, vn, 1.0), 2.0)
    return q[..., 1:] * scale


def rotation_angle(q: jax.Array) -> jax.Array:
    """Angle (rad, in [0, pi]) of the rotation q."""
    return jnp.linalg.norm(quat_to_rotvec(q), axis=-1)


def quat_from_mat(r: jax.Array) -> jax.Array:
    """Rotation matrix -> unit quaternion (w x y z), Shepperd's method (stable branch choice)."""
    tr = jnp.trace(r)
    cands = jnp.stack([
        jnp.array([1.0 + tr, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]),
        jnp.array([r[2, 1] - r[1, 2], 1.0 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]]),
        jnp.array([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1.0 - r[0, 0] + r[1, 1] - r[2, 2], r[1, 2] + r[2, 1]]),
        jnp.array([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1.0 - r[0, 0] - r[1, 1] + r[2, 2]]),
    ])
    diag = jnp.array([tr, r[0, 0], r[1, 1], r[2, 2]])
    q = cands[jnp.argmax(diag)]
    return unit(q) * jnp.where(q[0] < 0, -1.0, 1.0)
