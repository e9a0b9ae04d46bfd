"""The sweep on MJX-JAX against the C MuJoCo reference sweep (conftest's sweep_reference):
batched model fields in one compile over a 2-device mesh, episode by episode. MJX-Warp's is
tests/backends/test_warp.py; the store's own behaviour (resume, chunks, processes) is
tests/study/test_sweep.py, on C MuJoCo."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import tomli_w
from presets import REFERENCE_KP_POS, TINY_BASE, assert_equivalent, tiny_spec

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


def test_batched_model_fields_share_one_compile_over_two_devices_and_agree_with_c_mujoco(tmp_path, sweep_reference):
    """MJX-JAX on a 2-device mesh (XLA_FLAGS=--xla_force_host_platform_device_count=2, in a
    subprocess): object.* axes are batched (stacked mjx.Model leaves, each episode its own
    grasp) and explore.eta is traced, so the four points are one compile group whose chunk's
    episode axis (model leaves included) is split over the two devices. The default radius
    and eta equal the C MuJoCo reference sweep's point at the same kp_pos
    (same configs; other code path, backend and mesh) to the chunk tolerances, episode by
    episode; another radius or eta changes the episodes
    (identical inputs in one vmap would give identical lanes). One test for both, since each
    costs an MJX-JAX compile of about a minute on 2 cores."""
    ref, _ = sweep_reference
    ref = ref[ref["controller.kp_pos"] == REFERENCE_KP_POS].reset_index(drop=True)  # the reference's point at this gain
    grid = [{"key": "controller.kp_pos", "values": [REFERENCE_KP_POS]},
            {"key": "object.half_extents_m", "values": [[0.025] * 3, [0.026] * 3]},
            {"key": "explore.eta", "values": [5e-5, 1e-3]}]
    f = tmp_path / "s.toml"
    spec = tiny_spec(base=TINY_BASE, grid=grid, chunk_size=12)
    f.write_text(tomli_w.dumps(spec.as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, "-m", "mjx_regrasp.study.cli", "sweep", str(f), "--out", str(out), "--no-progress"],
                   env=env, check=True, capture_output=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["devices"] == 2 and manifest["compile_groups"] == 1
    got = pd.read_parquet(out / "episodes.parquet")
    radius = got["object.half_extents_m"].map(lambda v: float(v[0]))
    default = got[(radius == 0.025) & (got["explore.eta"] == 5e-5)]
    default = default.drop(columns=["object.half_extents_m", "explore.eta"]).reset_index(drop=True)
    assert_equivalent(default.assign(point=ref["point"]), ref)
    lane = lambda r, eta, c: got.loc[(radius == r) & (got["explore.eta"] == eta), c].to_numpy()  # noqa: E731
    assert not np.array_equal(lane(0.025, 5e-5, "force_error_rms_n"), lane(0.026, 5e-5, "force_error_rms_n"))
    assert not np.array_equal(lane(0.025, 5e-5, "explore_phi_gain_0"), lane(0.025, 1e-3, "explore_phi_gain_0"))
