"""MJX-Warp against C MuJoCo: one scene's physics to named tolerances, then the tests'
reference sweep episode by episode. In one module, so that one process builds warp's kernels
(about 50 s on a 2-core CPU, cold; two modules on two workers built them twice).
`warp_scene` skips without warp-lang (CI, MJX_REGRASP_REQUIRE_WARP=1: fails)."""

import numpy as np
import pandas as pd
import pytest
from mujoco import mjx
from presets import REFERENCE_KP_POS, TINY_BASE, assert_equivalent, mj_held_rollout, tiny_spec

from mjx_regrasp.study import sweep
from mjx_regrasp.world import scene as scene_mod

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

CYCLES = 30  # 150 physics steps of 2 ms, welded throughout
QPOS_TOL = 2e-4  # warp float32: measured ~1e-5
SENSOR_TOL_N = 5e-3


def test_loads_in_mjx_warp(warp_scene):
    assert isinstance(warp_scene.model, mjx.Model)


def test_mjx_warp_matches_c_mujoco(warp_scene):
    zs, fixed = scene_mod.held_targets(warp_scene, CYCLES, CYCLES)
    d = scene_mod.open_loop_program(warp_scene)(scene_mod.reset(warp_scene, 1), zs, fixed)
    ref = mj_held_rollout(warp_scene, CYCLES)
    np.testing.assert_allclose(np.asarray(d.qpos[0]), ref.qpos, atol=QPOS_TOL)
    np.testing.assert_allclose(np.asarray(d.sensordata[0]), ref.sensordata, atol=SENSOR_TOL_N)


def test_warp_gives_the_same_episodes(tmp_path, sweep_reference, warp_scene):
    """One point of the reference sweep on MJX-Warp equals the C MuJoCo reference (float64
    physics on a thread pool, the same batched controller) episode by episode within the
    float32 tolerances (presets.CHUNK_ATOL; measured on the smoke sweep: C MuJoCo vs MJX-JAX
    within 6e-4 rad of rotation, 2e-4 rad of orientation error, 1e-3 N of force RMS). MJX-JAX
    is held to the same reference by tests/backends/test_sweep_backends.py (batched model
    fields, 2-device mesh)."""
    ref, _ = sweep_reference
    ref = ref[ref["controller.kp_pos"] == REFERENCE_KP_POS].reset_index(drop=True)
    out = tmp_path / "store"
    sweep.run_sweep(tiny_spec(base=TINY_BASE | {"sim": {"impl": "warp"}},
                              grid=[{"key": "controller.kp_pos", "values": [REFERENCE_KP_POS]}]), out, progress=False)
    got = pd.read_parquet(out / "episodes.parquet")
    assert_equivalent(got.assign(point=ref["point"]), ref)
