"""Shared, session-scoped scenes, params and jitted functions: JAX compiles are slow on 2 cores.

The simulator side is imported inside the fixtures that need it: the controller's tests (the
fast tier) never load it."""

from __future__ import annotations

import fcntl
import importlib.util
import os
import shutil
import tempfile

import jax
import pytest

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import load_config

enable_compilation_cache()
# grasps: a fresh folder a test session (nothing from earlier runs), made by the first process
# (xdist's controller) and inherited by its workers, their subprocesses and the notebooks'
# kernels, so that each object is synthesised once a session rather than once a process.
# The tests of the search itself turn it off (test_grasp_synthesis, test_grasp_cache)
if "PYTEST_XDIST_WORKER" not in os.environ:
    os.environ["MJX_REGRASP_GRASP_CACHE"] = tempfile.mkdtemp(prefix="mjx-regrasp-grasps-")

HAS_WARP = importlib.util.find_spec("warp") is not None

# pytest-xdist (`--dist loadfile --no-loadscope-reorder`, pyproject) hands whole modules (and
# notebooks) to its workers in collection order: the slowest (MJX compiles; `--durations=0`
# on the 2-core machine) go first and the short ones last, so the workers end together. A
# module that reads another's programs from the persistent compile cache comes after it:
# test_sensors' and test_bench's after test_scene's, test_cli's after test_rollout's, the
# benchmark notebook's after test_benchmark's, the tutorial's after test_render's. test_scene
# comes between the first two modules that use the reference sweep (sweep_reference, run once
# a session), so the workers do not compile the same programs at once
SLOWEST_FIRST = ("test_sweep_backends.py", "test_scene.py", "test_warp.py", "test_sweep.py",
                 "test_grasp_synthesis.py", "test_episode.py", "test_sensors.py", "test_benchmark.py",
                 "test_tune.py", "test_render.py", "estimator.ipynb", "test_c_mujoco.py", "test_rollout.py",
                 "test_bench.py", "test_controller.py", "benchmark.ipynb", "test_randomize.py", "test_cli.py",
                 "test_models.py", "tutorial.ipynb")


def pytest_unconfigure(config):
    if "PYTEST_XDIST_WORKER" not in os.environ:  # the process that made the session's grasp folder
        shutil.rmtree(os.environ["MJX_REGRASP_GRASP_CACHE"], ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.suffix == ".ipynb":  # nbmake's notebook runs: whole episodes
            item.add_marker(pytest.mark.slow)
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


@pytest.fixture(scope="session")
def cfg():
    """The default config on MJX-JAX (the default sim.impl, auto, is C MuJoCo on a CPU) with the
    paper's gait (R, M, F, T, no RETURN): the config of the MJX scene fixtures below."""
    return load_config(overrides=["sim.impl=jax", "gait.preset=paper"])


@pytest.fixture(scope="session")
def params(cfg):
    """The default config's traced numbers (gains, Algorithm 1, the paper's noise)."""
    from mjx_regrasp.world import params as params_mod

    return params_mod.from_config(cfg)


@pytest.fixture(scope="session")
def scene(cfg):
    """float32 MJX-JAX scene, as sweeps run it."""
    from mjx_regrasp.world import scene as scene_mod

    return scene_mod.make_scene(cfg)


@pytest.fixture(scope="session")
def scene64(cfg):
    """float64 scene for tight comparisons with C MuJoCo; use it only inside jax.enable_x64(True)."""
    from mjx_regrasp.world import scene as scene_mod

    with jax.enable_x64(True):
        return scene_mod.make_scene(cfg)


@pytest.fixture(scope="session")
def programs():
    """Compiled episode programs shared by every test of the session (runtime.program's cache)."""
    return {}


@pytest.fixture(scope="session")
def warp_scene():
    if not HAS_WARP:
        if os.environ.get("MJX_REGRASP_REQUIRE_WARP") == "1":  # CI: a missing backend is a failure
            pytest.fail("MJX_REGRASP_REQUIRE_WARP=1 but warp-lang is not installed")
        pytest.skip("warp-lang is not installed (pip install 'mjx-regrasp[warp]')")
    from mjx_regrasp.world import scene as scene_mod

    return scene_mod.make_scene(load_config(overrides=["sim.impl=warp"]))


@pytest.fixture(scope="session")
def sweep_reference(tmp_path_factory, programs):
    """The tests' reference sweep (presets.tiny_spec, C MuJoCo) run once a session: (episodes,
    store folder). Under xdist the first worker to ask runs it into the session's shared
    folder while the others wait on a lock, then read it. The store tests resume it,
    re-chunk it, kill it; the backend tests rerun it on MJX. Nothing may write into its folder."""
    import pandas as pd
    from presets import tiny_spec

    from mjx_regrasp.study import sweep

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # this session's folder, shared by its workers
    out = root / "reference" / "store"
    with open(root / "reference.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "episodes.parquet").exists():  # written last: a finished sweep
            sweep.run_sweep(tiny_spec(), out, resume=out.exists(), progress=False, programs=programs)
    return pd.read_parquet(out / "episodes.parquet"), out
