"""The unknown object: shapes, the egg's convex mesh, and the surface as the experimenter
knows it (for grasp synthesis and rendering). The controller never imports this module
(tests/test_architecture.py): it learns the object only by touch and vision.

Shapes (config.ObjectConfig documents how each uses `half_extents_m`): sphere, ellipsoid,
capsule and cylinder are MuJoCo primitives; the egg is a convex mesh made here, a sphere
stretched along z by the smooth profile rho(t) = sqrt(1 - t^2) (1 + EGG_ASYMMETRY t),
t = z / half length, rescaled so its widest cross-section has the configured half widths.
The cylinder has edges: kept as the stress case of a "smooth object" method.

`surface(cfg, dirs)`: where a ray from the object's origin along each direction leaves the
object, and the outward normal there, both in the object frame. It bisects a signed distance
that is exact in sign for every shape (the egg: its hull's facets, which is what MuJoCo
collides with), so grasp targets sit on the collision surface, not on an idealised one.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import ConvexHull

from mjx_regrasp.config import ObjectConfig

SHAPES = ("sphere", "ellipsoid", "capsule", "cylinder", "egg")
EGG_ASYMMETRY = 0.2  # rho's skew: the blunt end's widest section lies at t = 0.2 / (1 + ...)
EGG_RINGS = 12  # latitude rings between the poles
EGG_SEGMENTS = 16  # vertices per ring: 12 x 16 + 2 poles = 194 vertices (at most 200)
_RAY_MAX_M = 0.5  # bisection bracket along a ray from the origin
_BISECT_ITERS = 60
_GRAD_STEP_M = 1e-6


def _egg_profile(t: np.ndarray) -> np.ndarray:
    return np.sqrt(np.clip(1.0 - t**2, 0.0, None)) * (1.0 + EGG_ASYMMETRY * t)


_EGG_PEAK = float(_egg_profile(np.linspace(-1, 1, 200_001)).max())


def egg_mesh(half_extents_m) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and outward triangles (m, 3) of the egg, object frame (origin: the
    middle of its length; widest half widths hx, hy; half length hz)."""
    hx, hy, hz = (float(h) for h in half_extents_m)
    theta = np.pi * np.arange(1, EGG_RINGS + 1) / (EGG_RINGS + 1)
    phi = 2 * np.pi * np.arange(EGG_SEGMENTS) / EGG_SEGMENTS
    t = np.cos(theta)[:, None]
    rho = _egg_profile(t) / _EGG_PEAK
    ring = np.stack(np.broadcast_arrays(hx * rho * np.cos(phi), hy * rho * np.sin(phi), hz * t), -1)
    verts = np.concatenate([[[0.0, 0.0, hz]], ring.reshape(-1, 3), [[0.0, 0.0, -hz]]])
    hull = ConvexHull(verts)
    faces = hull.simplices.copy()
    # orient every triangle outward (scipy's simplices carry no consistent winding)
    centre = verts.mean(0)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return verts, faces


def _sdf(cfg: ObjectConfig, x: np.ndarray) -> np.ndarray:
    """Signed distance to the surface (m), exact in sign; exact in value for sphere,
    capsule and (inside) cylinder and egg."""
    hx, hy, hz = cfg.half_extents_m
    if cfg.shape == "sphere":
        return np.linalg.norm(x, axis=-1) - hx
    if cfg.shape == "ellipsoid":
        a = np.array([hx, hy, hz])
        return (np.linalg.norm(x / a, axis=-1) - 1.0) * a.min()
    if cfg.shape == "capsule":
        h = hz - hx
        axis = np.zeros_like(x)
        axis[..., 2] = np.clip(x[..., 2], -h, h)
        return np.linalg.norm(x - axis, axis=-1) - hx
    if cfg.shape == "cylinder":
        return np.maximum(np.linalg.norm(x[..., :2], axis=-1) - hx, np.abs(x[..., 2]) - hz)
    if cfg.shape == "egg":
        # outward unit normals n and offsets b: n.x + b <= 0 (half_extents_m: a tuple of floats)
        eq = _egg_hull(cfg.half_extents_m).equations
        return (x @ eq[:, :3].T + eq[:, 3]).max(-1)
    raise ValueError(f"object.shape: expected one of {list(SHAPES)}, got {cfg.shape!r}")


@functools.lru_cache(maxsize=64)
def _egg_hull(half_extents_m: tuple[float, float, float]) -> ConvexHull:
    """The egg's hull (its facets are the signed distance), once per size."""
    return ConvexHull(egg_mesh(half_extents_m)[0])


def surface(cfg: ObjectConfig, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 3) where rays from the origin along `dirs` (n, 3) leave the object, and the
    outward unit normals there (the signed distance's gradient), object frame."""
    d = np.asarray(dirs, float)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    lo = np.zeros(d.shape[:-1])
    hi = np.full(d.shape[:-1], _RAY_MAX_M)
    for _ in range(_BISECT_ITERS):
        mid = 0.5 * (lo + hi)
        inside = _sdf(cfg, mid[..., None] * d) < 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    p = 0.5 * (lo + hi)[..., None] * d
    grad = np.stack([(_sdf(cfg, p + e) - _sdf(cfg, p - e)) for e in _GRAD_STEP_M * np.eye(3)], -1)
    return p, grad / np.linalg.norm(grad, axis=-1, keepdims=True)


def extent_m(cfg: ObjectConfig) -> float:
    """The object's largest size across (m): what "a 3 to 7 cm object" means here."""
    hx, hy, hz = cfg.half_extents_m
    if cfg.shape == "sphere":
        return 2 * hx
    if cfg.shape in ("capsule", "cylinder"):
        return 2 * max(hx, hz)
    return 2 * max(hx, hy, hz)


def geom_size(cfg: ObjectConfig) -> list[float]:
    """MuJoCo's geom size of a primitive shape (the egg is a mesh: its size is unused)."""
    hx, hy, hz = cfg.half_extents_m
    return {"sphere": [hx, 0, 0], "ellipsoid": [hx, hy, hz], "capsule": [hx, hz - hx, 0],
            "cylinder": [hx, hz, 0], "egg": [0, 0, 0]}[cfg.shape]
