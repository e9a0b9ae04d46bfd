"""The disk cache of grasp synthesis (world/grasp_cache.py) and the process's own: a kept
result is the one the search gave, bit for bit, and is read only by the same code and inputs.
The search itself is replaced by a stand-in here (its own tests: test_grasp_synthesis.py)."""

import subprocess
import sys

import numpy as np
import pytest

from mjx_regrasp.config import load_config
from mjx_regrasp.world import grasp_cache, grasp_synthesis, scene

GRASP = grasp_synthesis.Grasp(
    object_pos_palm_m=np.array([0.01, -0.04, 0.126]), object_quat_palm=np.array([0.5, 0.5, 0.5, 0.5]),
    azimuth_rad=np.array([np.pi, 1.309, 0.0, -1.309]), z_touch=np.linspace(0.1, 1.4, 14, dtype=np.float32),
    z_press=np.linspace(0.2, 1.5, 14), contacts_palm_m=np.arange(12.0).reshape(4, 3) / 100,
    normals_palm=np.eye(4, 3), margins={"cone_fraction": 0.7778, "carry_margin": float("inf"),
                                        "closest_link": "rf_middle (geom 12)", "elevation_rad": 0.0})


@pytest.fixture
def search(monkeypatch, tmp_path):
    """grasp synthesis replaced by a stand-in that counts its calls (a radius of 3 cm has no
    grasp), the disk cache in a fresh folder and the process's cache empty."""
    calls = []

    def synthesize(cfg, *args):
        calls.append(cfg.object.half_extents_m)
        if cfg.object.half_extents_m[0] == 0.03:
            raise grasp_synthesis.GraspError("grasp: no contact pattern holds the stand-in")
        return GRASP

    monkeypatch.setattr(grasp_synthesis, "synthesize", synthesize)
    monkeypatch.setenv("MJX_REGRASP_GRASP_CACHE", str(tmp_path / "grasps"))
    scene._grasp_cached.cache_clear()
    yield calls
    scene._grasp_cached.cache_clear()


def _cfg(radius_m, *more):
    return load_config(overrides=[f"object.half_extents_m=[{radius_m}, {radius_m}, {radius_m}]", *more])


def _assert_same(a, b):
    for field in grasp_cache.ARRAYS:
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), field
    assert a.margins == b.margins


def test_a_later_process_reads_the_grasp_and_the_refusal_from_disk(search, tmp_path):
    first = scene.grasp_for(_cfg(0.025))
    with pytest.raises(grasp_synthesis.GraspError, match="stand-in"):
        scene.grasp_for(_cfg(0.03))
    assert len(search) == 2 and len(list((tmp_path / "grasps").glob("*.npz"))) == 2
    scene._grasp_cached.cache_clear()  # what a new process starts with
    again = scene.grasp_for(_cfg(0.025))
    with pytest.raises(grasp_synthesis.GraspError, match="no contact pattern holds the stand-in"):
        scene.grasp_for(_cfg(0.03))
    assert len(search) == 2  # neither searched again
    _assert_same(again, first)
    _assert_same(again, GRASP)


def test_other_inputs_or_other_code_search_again(search, monkeypatch):
    scene.grasp_for(_cfg(0.025))
    scene.grasp_for(_cfg(0.025, "controller.kp_pos=0.5"))  # not an input of the grasp: the same entry
    assert len(search) == 1
    for other in (["object.friction=0.9"], ["grasp.carry_rad=0.1"], ["gait.preset=paper"]):
        scene._grasp_cached.cache_clear()
        scene.grasp_for(_cfg(0.025, *other))
    assert len(search) == 4
    scene._grasp_cached.cache_clear()
    monkeypatch.setattr(grasp_cache, "code_fingerprint", lambda: "other code")
    scene.grasp_for(_cfg(0.025))
    assert len(search) == 5


def test_a_torn_entry_is_searched_again_and_rewritten(search, tmp_path):
    scene.grasp_for(_cfg(0.025))
    (entry,) = (tmp_path / "grasps").glob("*.npz")
    entry.write_bytes(entry.read_bytes()[:100])
    scene._grasp_cached.cache_clear()
    _assert_same(scene.grasp_for(_cfg(0.025)), GRASP)
    assert len(search) == 2
    scene._grasp_cached.cache_clear()
    scene.grasp_for(_cfg(0.025))
    assert len(search) == 2


def test_off_keeps_nothing_on_disk(search, monkeypatch, tmp_path):
    monkeypatch.setenv("MJX_REGRASP_GRASP_CACHE", "off")
    scene.grasp_for(_cfg(0.025))
    scene._grasp_cached.cache_clear()
    scene.grasp_for(_cfg(0.025))
    assert len(search) == 2 and not (tmp_path / "grasps").exists()


def test_a_process_keeps_every_object_of_a_large_sweep(search, monkeypatch):
    """A sweep asks for each drawn object's grasp before its chunks run and again as each
    chunk builds its scenes: the process keeps more objects than the benchmark draws."""
    monkeypatch.setenv("MJX_REGRASP_GRASP_CACHE", "off")
    model, hand = scene.build_mj_model(_cfg(0.025)), scene.hand_model.from_mj_model(scene.build_hand_model())
    monkeypatch.setattr(scene, "build_mj_model", lambda cfg, path=None: model)  # the stand-in ignores them
    monkeypatch.setattr(scene.hand_model, "from_mj_model", lambda m: hand)
    radii = [0.02 + 1e-5 * i for i in range(400)]
    for _ in range(2):
        for r in radii:
            scene.grasp_for(_cfg(r))
    assert len(search) == len(radii) <= scene.GRASPS_KEPT


def test_the_key_covers_every_module_that_grasp_synthesis_loads():
    """The fingerprint's sources are every package module that importing the scene and
    grasp synthesis loads (a fresh interpreter), and not the controller's loop."""
    code = ("import sys; import mjx_regrasp.world.scene, mjx_regrasp.world.grasp_synthesis; "
            "print(' '.join(m for m in sys.modules if m.startswith('mjx_regrasp.')))")
    loaded = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    names = {str(f.relative_to(grasp_cache.PACKAGE).with_suffix("")).replace("/", ".").removesuffix(".__init__")
             for f in grasp_cache.sources()}
    assert {m.removeprefix("mjx_regrasp.") for m in loaded} <= names
    assert {"world.grasp_synthesis", "controller.kinematics", "controller.force_planner", "config.schema"} <= names
    assert not {"controller.core", "controller.estimation", "world.episode", "backends.c_mujoco"} & names
