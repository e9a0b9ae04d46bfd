"""Running sweeps (sweep.py): the chunked store, resume after a crash or SIGKILL, results
independent of chunk size and device count, batched model fields, the sweep figures."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
import tomli_w
from presets import TINY_BASE, tiny_spec

from mjx_regrasp import sweep
from mjx_regrasp.config import ConfigError, merge_overrides
from mjx_regrasp.figures import plot_sweep
from mjx_regrasp.sweep_spec import parse_sweep

# Different vmap batch sizes reorder float32 sums in the contact solve and the dynamics
# amplifies that (measured: 2.5e-3 rad in the achieved rotation, i.e. 3 % of one 5 deg step, and
# 0.02 N in one episode's force-error RMS, for another chunk size and for a 2-device mesh alike).
# Per-episode values are therefore equal only to these tolerances in float32. Tolerances by unit:
# stability_branch_fraction counts exploring cycles below a threshold: where phi_s grazes it,
# float32 rounding moves the crossing by a few cycles (measured 2 of a tiny episode's 20 at
# 241ef4e; 5 of 20 in one episode at 8ba6305, where the one-device reference differs from the
# 2-device, 2-process, C MuJoCo and warp runs, which agree with each other)
CHUNK_ATOL = {"_rad": 5e-3, "_m": 2e-4, "_n": 5e-2, "branch_fraction": 0.3}
CHUNK_RTOL_OTHER = 0.1  # explore_phi_gain: finite differences of a noisy objective


def _assert_equivalent(got, ref):
    """Same episodes; flags and counts equal, values within the float32 tolerances above."""
    for c in ref.columns:
        if ref[c].dtype == bool or np.issubdtype(ref[c].dtype, np.integer):
            assert (got[c] == ref[c]).all(), c
        else:
            atol = next((v for k, v in CHUNK_ATOL.items() if c.endswith(k)), None)
            if atol is None:
                np.testing.assert_allclose(got[c], ref[c], rtol=CHUNK_RTOL_OTHER, atol=0.05, err_msg=c)
            else:
                np.testing.assert_allclose(got[c], ref[c], atol=atol, err_msg=c)


_spec = tiny_spec


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory, programs):
    out = tmp_path_factory.mktemp("ref") / "store"
    sweep.run_sweep(_spec(), out, progress=False, programs=programs)
    return pd.read_parquet(out / "episodes.parquet"), out


def test_store_layout_and_manifest(reference_run):
    episodes, out = reference_run
    assert len(episodes) == 6 and set(episodes["point"]) == {0, 1}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["chunks_total"] == 3 and len(manifest["chunks_done"]) == 3 and "finished" in manifest
    assert manifest["sim_impl"] == ["mujoco"]  # tiny_spec's C MuJoCo
    for k in ("package_version", "jax", "mujoco", "device", "started", "git_commit"):
        assert k in manifest
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["n"]) == [3, 3]
    assert {"success_ci_low", "success_ci_high", "position_error_max_m_ci_low"} <= set(summary.columns)


def test_existing_store_is_refused_without_resume(reference_run):
    _, out = reference_run
    with pytest.raises(ConfigError, match="--resume"):
        sweep.run_sweep(_spec(), out, progress=False)
    with pytest.raises(ConfigError, match="different sweep"):
        sweep.run_sweep(_spec(seed=2), out, resume=True, progress=False)


def test_resume_after_a_crash_between_chunks_gives_identical_results(tmp_path, reference_run, programs):
    ref, _ = reference_run
    out = tmp_path / "store"

    def crash(i):
        if i == 0:
            raise KeyboardInterrupt("simulated crash after the first chunk")

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(_spec(), out, progress=False, after_chunk=crash, programs=programs)
    assert len(list((out / "chunks").glob("*.parquet"))) == 1 and not (out / "episodes.parquet").exists()
    # a crash in the middle of writing the next chunk leaves a temporary file behind
    (out / "chunks" / "g000_c00001.parquet.tmp").write_bytes(b"partial")
    n_programs = len(programs)
    sweep.run_sweep(_spec(), out, resume=True, progress=False, programs=programs)
    assert len(programs) == n_programs, "the resumed run compiled its program again"
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref)


def test_results_do_not_depend_on_chunk_size(tmp_path, reference_run):
    ref, _ = reference_run
    out = tmp_path / "store"
    sweep.run_sweep(_spec(chunk_size=3), out, progress=False)
    got = pd.read_parquet(out / "episodes.parquet")
    _assert_equivalent(got, ref)


def test_sigkill_then_resume(tmp_path, reference_run):
    ref, _ = reference_run
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(_spec().as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    cmd = [sys.executable, "-m", "mjx_regrasp.cli", "sweep", str(f), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 600
    # kill it as soon as the first chunk is on disk (between chunks or inside the next one)
    while time.time() < deadline and proc.poll() is None and not list(out.glob("chunks/*.parquet")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "episodes.parquet").exists(), "the run finished before it could be killed"
    # resumed in a fresh process too: its first lowering of the program is the one the
    # persistent compile cache already holds (a second lowering in this process would not be)
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref)


def test_model_and_explore_fields_share_one_compile_and_agree_with_the_plain_path(tmp_path, reference_run):
    """MJX-JAX: object.* axes are batched (stacked mjx.Model leaves, each episode its own
    grasp) and explore.eta is traced: one compile group. The default point equals the
    reference sweep's kp_pos = 0.8 point (same config; other code path and backend: C MuJoCo)
    to the chunk tolerances; another radius or eta changes the episodes (identical inputs in
    one vmap would give identical lanes)."""
    ref, _ = reference_run
    grid = [{"key": "object.half_extents_m", "values": [[0.025] * 3, [0.026] * 3]},
            {"key": "explore.eta", "values": [5e-5, 1e-3]}]
    out = tmp_path / "store"
    sweep.run_sweep(_spec(base=TINY_BASE, grid=grid, chunk_size=12), out, progress=False)
    assert json.loads((out / "manifest.json").read_text())["compile_groups"] == 1
    got = pd.read_parquet(out / "episodes.parquet")
    default = got[got["point"] == 0].drop(columns=["object.half_extents_m", "explore.eta"]).reset_index(drop=True)
    plain = ref[ref["controller.kp_pos"] == 0.8].drop(columns=["controller.kp_pos"]).reset_index(drop=True)
    _assert_equivalent(default, plain.assign(point=0))
    lane = lambda p, c: got.loc[got["point"] == p, c].to_numpy()  # noqa: E731
    assert not np.array_equal(lane(0, "force_error_rms_n"), lane(2, "force_error_rms_n"))  # radius 0.026
    assert not np.array_equal(lane(0, "explore_phi_gain_0"), lane(1, "explore_phi_gain_0"))  # eta 1e-3


def test_two_devices_shard_the_episodes_and_agree_with_one(tmp_path, reference_run):
    """XLA_FLAGS=--xla_force_host_platform_device_count=2: MJX-JAX's chunk episode axis is
    split over a 2-device mesh. Same episodes and flags as the reference; values within the
    chunk-size tolerances (each device runs a smaller float32 batch)."""
    ref, _ = reference_run
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(_spec(base=TINY_BASE).as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, "-m", "mjx_regrasp.cli", "sweep", str(f), "--out", str(out), "--no-progress"],
                   env=env, check=True, capture_output=True)
    assert json.loads((out / "manifest.json").read_text())["devices"] == 2
    got = pd.read_parquet(out / "episodes.parquet")
    _assert_equivalent(got, ref)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_share_one_store_and_agree_with_one(tmp_path, reference_run):
    """The multi-host command line, as two local processes (jax.distributed over Gloo) with
    one shared --out: process 0 alone creates and writes the store, each process computes
    its half of every chunk (on C MuJoCo: the split and the gather do not depend on the
    backend; the sharding over devices is the test above); the episodes equal a one-process
    run within the float32 tolerances (each process runs a smaller batch)."""
    ref, _ = reference_run
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(_spec().as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    port = _free_port()
    cmd = [sys.executable, "-m", "mjx_regrasp.cli", "sweep", str(f), "--out", str(out), "--no-progress",
           "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id"]
    procs = [subprocess.Popen(cmd + [str(i)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    logs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], logs[0][-1500:] + logs[1][-1500:]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["processes"] == 2 and len(manifest["chunks_done"]) == manifest["chunks_total"]
    _assert_equivalent(pd.read_parquet(out / "episodes.parquet"), ref)


@pytest.mark.parametrize("impl", ["jax", "warp"])
def test_every_backend_gives_the_same_episodes(tmp_path, reference_run, impl, request):
    """The same sweep on MJX-JAX and on MJX-Warp equals the C MuJoCo reference (sim.impl =
    "mujoco": float64 physics on a thread pool, the same batched controller) episode by
    episode within the float32 tolerances above (measured on the smoke sweep: C MuJoCo vs
    MJX-JAX within 6e-4 rad of rotation, 2e-4 rad of orientation error, 1e-3 N of force RMS)."""
    if impl == "warp":
        request.getfixturevalue("warp_scene")  # skips (or, in CI, fails) without warp-lang
    ref, _ = reference_run
    spec = _spec(base=TINY_BASE | {"sim": {"impl": impl}})
    out = tmp_path / "store"
    sweep.run_sweep(spec, out, progress=False)
    _assert_equivalent(pd.read_parquet(out / "episodes.parquet"), ref)


def test_every_shape_holds_one_finger_visit_and_a_point_without_a_grasp_is_counted(tmp_path):
    """Issue 13: one closed-loop episode per shape (C MuJoCo physics, the paper's noise) holds
    the object through a finger visit; a zipped axis sets shape and size together; the 7 cm
    sphere, which has no grasp, is a counted point (no_grasp), not a crash."""
    shapes = [["sphere", [0.02, 0.02, 0.02]], ["ellipsoid", [0.016, 0.02, 0.017]],
              ["capsule", [0.0175, 0.0175, 0.025]], ["cylinder", [0.016, 0.016, 0.02]],
              ["egg", [0.0228, 0.0228, 0.03]], ["sphere", [0.035, 0.035, 0.035]]]
    base = merge_overrides(TINY_BASE, ["sim.impl='mujoco'"])
    spec = parse_sweep({"name": "shapes", "base": base, "episodes_per_point": 1, "seed": 0, "chunk_size": 1,
                        "grid": [{"keys": ["object.shape", "object.half_extents_m"], "values": shapes}]})
    out = sweep.run_sweep(spec, tmp_path / "s", progress=False)
    s = pd.read_csv(out / "summary.csv")
    assert list(s["object.shape"]) == [sh for sh, _ in shapes]
    np.testing.assert_allclose(s["object_extent_m"], [0.04, 0.04, 0.05, 0.04, 0.06, 0.07])
    held, no_grasp = s.iloc[:5], s.iloc[5]
    assert (held["held"] == 1).all() and (held["dropped"] == 0).all(), held[["object.shape", "held"]]
    assert (no_grasp["n"], no_grasp["no_grasp"], no_grasp["held"], no_grasp["success_rate"]) == (1, 1, 0, 0.0)
    manifest = json.loads((out / "manifest.json").read_text())
    assert "link" in manifest["no_grasp"]["5"] and "mf_middle" in manifest["no_grasp"]["5"]
    assert manifest["compile_groups"] == 5  # one per shape: the geom type is compiled in
    assert any(p.name == "shapes.png" for p in plot_sweep(out))
