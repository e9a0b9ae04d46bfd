"""The object set (objects.py): the egg's mesh is convex and closed, and the surface the grasp
synthesis aims at is the one MuJoCo collides with, for every shape (rays against a one-geom
model of each shape)."""

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from mjx_regrasp.config import load_config
from mjx_regrasp.world import objects, scene

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

SURFACE_TOL_M = 1e-7  # bisection (60 halvings of 0.5 m) and float64 ray casting: far below any contact scale
NORMAL_TOL = 1e-3  # finite-difference gradient of the signed distance, 1 um steps

SHAPES = {"sphere": (0.02, 0.02, 0.02), "ellipsoid": (0.016, 0.02, 0.017), "capsule": (0.014, 0.014, 0.02),
          "cylinder": (0.016, 0.016, 0.02), "egg": (0.0152, 0.0152, 0.02)}


def _object_cfg(shape, half):
    return load_config(overrides=[f"object.shape={shape}", f"object.half_extents_m={list(half)}"]).object


def test_egg_mesh_is_convex_closed_and_small():
    verts, faces = objects.egg_mesh((0.019, 0.017, 0.025))
    assert len(verts) <= 200
    hull = ConvexHull(verts)
    assert len(hull.vertices) == len(verts)  # every vertex on the hull: convex
    edges = {}
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            edges.setdefault(tuple(sorted((a, b))), []).append((a, b))
    assert all(len(e) == 2 for e in edges.values())  # every edge shared by two triangles: closed
    assert all(e[0] != e[1] for e in edges.values())  # opposite windings: consistently oriented
    assert len(verts) - len(edges) + len(faces) == 2  # Euler: a sphere's topology
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), a - verts.mean(0)) > 0).all()  # outward
    np.testing.assert_allclose(np.ptp(verts, axis=0) / 2, (0.019, 0.017, 0.025), rtol=0.02)
    # smooth: neighbouring facet normals turn by less than 30 deg
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    by_edge = {}
    for i, f in enumerate(faces):
        for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            by_edge.setdefault(tuple(sorted(e)), []).append(i)
    turn = [np.degrees(np.arccos(np.clip(n[i] @ n[j], -1, 1))) for i, j in by_edge.values()]
    assert max(turn) < 30


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_surface_is_where_mujoco_collides(shape):
    o = _object_cfg(shape, SHAPES[shape])
    spec = mujoco.MjSpec()
    g = spec.worldbody.add_body().add_geom()
    if shape == "egg":
        v, f = objects.egg_mesh(o.half_extents_m)
        mesh = spec.add_mesh()
        mesh.name, mesh.uservert, mesh.userface = "egg", v.reshape(-1).tolist(), f.reshape(-1).tolist()
        g.type, g.meshname = mujoco.mjtGeom.mjGEOM_MESH, "egg"
    else:
        g.type, g.size = scene.GEOM_TYPES[shape], objects.geom_size(o)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    dirs = np.random.default_rng(0).normal(size=(64, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    p, n = objects.surface(o, dirs)
    for i in range(len(dirs)):
        start = dirs[i] * 0.3
        dist = mujoco.mj_ray(m, d, start, -dirs[i], None, 1, -1, np.array([-1], np.int32))
        assert np.linalg.norm(start - dist * dirs[i] - p[i]) < SURFACE_TOL_M
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert (np.einsum("ij,ij->i", n, dirs) > 0).all()  # outward
    if shape == "sphere":
        np.testing.assert_allclose(n, dirs, atol=NORMAL_TOL)
    if shape == "ellipsoid":  # the implicit function's gradient
        a = np.asarray(o.half_extents_m)
        grad = p / a**2
        np.testing.assert_allclose(n, grad / np.linalg.norm(grad, axis=1, keepdims=True), atol=NORMAL_TOL)


def test_extent_is_the_largest_size_across():
    assert objects.extent_m(_object_cfg("sphere", (0.02, 0.01, 0.01))) == pytest.approx(0.04)
    assert objects.extent_m(_object_cfg("capsule", (0.01, 0.01, 0.03))) == pytest.approx(0.06)
    assert objects.extent_m(_object_cfg("ellipsoid", (0.01, 0.035, 0.02))) == pytest.approx(0.07)


def test_every_shape_compiles_into_the_scene_with_its_mass():
    for shape, half in SHAPES.items():
        cfg = load_config(overrides=[f"object.shape={shape}", f"object.half_extents_m={list(half)}",
                                     "object.mass_kg=0.07"])
        m = scene.build_mj_model(cfg)
        g = m.geom(scene.OBJECT_GEOM)
        expected = mujoco.mjtGeom.mjGEOM_MESH if shape == "egg" else scene.GEOM_TYPES[shape]
        assert g.type[0] == expected
        assert m.body_mass[m.body(scene.OBJECT_BODY).id] == pytest.approx(0.07)
        excluded = m.nexclude == 1
        assert excluded == (shape in scene.NO_PALM_COLLISION)
