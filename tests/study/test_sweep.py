"""Running sweeps (sweep.py): the chunked store, resume after a crash or SIGKILL, episodes
bit-identical for any chunk size, process count or a lone re-run, shapes as sweep points, the
sweep figures. The same sweep on each MJX backend is tests/test_sweep_backends.py."""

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

from mjx_regrasp.config import ConfigError, merge_overrides
from mjx_regrasp.study import experiments, sweep
from mjx_regrasp.study.figures import plot_sweep
from mjx_regrasp.study.sweep_spec import parse_sweep

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


def test_store_layout_and_manifest(sweep_reference):
    episodes, out = sweep_reference
    assert len(episodes) == 6 and set(episodes["point"]) == {0, 1}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["chunks_total"] == 3 and len(manifest["chunks_done"]) == 3 and "finished" in manifest
    assert manifest["sim_impl"] == ["mujoco"]  # tiny_spec's C MuJoCo
    for k in ("package_version", "jax", "mujoco", "device", "started", "git_commit"):
        assert k in manifest
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["n"]) == [3, 3]
    assert {"success_ci_low", "success_ci_high", "position_error_max_m_ci_low"} <= set(summary.columns)


def test_existing_store_is_refused_without_resume(sweep_reference):
    _, out = sweep_reference
    with pytest.raises(ConfigError, match="--resume"):
        sweep.run_sweep(tiny_spec(), out, progress=False)
    with pytest.raises(ConfigError, match="different sweep"):
        sweep.run_sweep(tiny_spec(seed=2), out, resume=True, progress=False)


def test_resume_after_a_crash_between_chunks_gives_identical_results(tmp_path, sweep_reference, programs):
    ref, _ = sweep_reference
    out = tmp_path / "store"

    def crash(i):
        if i == 0:
            raise KeyboardInterrupt("simulated crash after the first chunk")

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(tiny_spec(), out, progress=False, after_chunk=crash, programs=programs)
    assert len(list((out / "chunks").glob("*.parquet"))) == 1 and not (out / "episodes.parquet").exists()
    # a crash in the middle of writing the next chunk leaves a temporary file behind
    (out / "chunks" / "g000_c00001.parquet.tmp").write_bytes(b"partial")
    n_programs = len(programs)
    sweep.run_sweep(tiny_spec(), out, resume=True, progress=False, programs=programs)
    assert len(programs) == n_programs, "the resumed run compiled its program again"
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref)


def test_episodes_are_bit_identical_for_any_chunk_size_and_alone(tmp_path, sweep_reference, programs):
    """On the CPU default backend (C MuJoCo, the controller in fixed blocks) an episode's
    values are a function of (config, seed, episode index) alone: chunks of 1, 3 and 8 (the
    reference has 2) and a lone re-run of one episode (`episode --from-store`) give the same
    bits."""
    ref, ref_dir = sweep_reference
    for chunk in (1, 3, 8):
        out = tmp_path / f"c{chunk}"
        sweep.run_sweep(tiny_spec(chunk_size=chunk), out, progress=False, programs=programs)
        pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref, check_exact=True)
    _, m, _ = experiments.store_episode(ref_dir, 1, 2, programs=programs)
    row = ref[(ref["point"] == 1) & (ref["episode"] == 2)].iloc[0]
    for k, v in m.items():
        assert np.array_equal(np.asarray(v)[0], row[k], equal_nan=True), k


def test_sigkill_then_resume(tmp_path, sweep_reference):
    ref, _ = sweep_reference
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(tiny_spec().as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    cmd = [sys.executable, "-m", "mjx_regrasp.study.cli", "sweep", str(f), "--out", str(out), "--no-progress"]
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


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_share_one_store_and_agree_with_one(tmp_path, sweep_reference):
    """The multi-host command line, as two local processes (jax.distributed over Gloo) with
    one shared --out: process 0 alone creates and writes the store, each process computes
    its half of every chunk (on C MuJoCo: the split and the gather do not depend on the
    backend; the sharding over devices is the test above); the episodes are a one-process
    run's, bit for bit (C MuJoCo: the controller in fixed blocks whatever each process's share)."""
    ref, _ = sweep_reference
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(tiny_spec(chunk_size=4).as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    port = _free_port()
    cmd = [sys.executable, "-m", "mjx_regrasp.study.cli", "sweep", str(f), "--out", str(out), "--no-progress",
           "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id"]
    procs = [subprocess.Popen(cmd + [str(i)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    try:
        logs = [p.communicate(timeout=600)[0] for p in procs]
    finally:  # a hung run is killed, not left behind
        for p in procs:
            p.kill()
    assert [p.returncode for p in procs] == [0, 0], logs[0][-1500:] + logs[1][-1500:]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["processes"] == 2 and len(manifest["chunks_done"]) == manifest["chunks_total"]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref, check_exact=True)


def test_every_shape_holds_one_finger_visit_and_a_point_without_a_grasp_is_counted(tmp_path):
    """One closed-loop episode per shape (C MuJoCo physics, the paper's noise) holds
    the object through a finger visit; a zipped axis sets shape and size together; the 7 cm
    cylinder, which has no grasp, is a counted point (no_grasp), not a crash (its search ends
    in 6 s, the 6 cm one's in 17 s: test_grasp_synthesis has both)."""
    shapes = [["sphere", [0.02, 0.02, 0.02]], ["ellipsoid", [0.016, 0.02, 0.017]],
              ["capsule", [0.0175, 0.0175, 0.025]], ["cylinder", [0.016, 0.016, 0.02]],
              ["egg", [0.0228, 0.0228, 0.03]], ["cylinder", [0.028, 0.028, 0.035]]]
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
    assert manifest["compile_groups"] == 1  # C MuJoCo: every episode steps its own MjModel, one program
    assert any(p.name == "shapes.png" for p in plot_sweep(out))


def test_a_finished_groups_program_is_released_before_the_next_is_built(tmp_path, sweep_reference, programs,
                                                                        monkeypatch):
    """A sweep holds a compile group's program only while that group's chunks run: one of many
    groups (drawn cycle counts, orders) would otherwise keep every compiled program to the end
    and run the process out of memory. Each group here gets a fresh handle onto the
    reference's compiled program (no new compile); what is checked is that the sweep drops the
    first group's handle before it asks for the second's, and every handle by the end."""
    import gc
    import weakref

    from mjx_regrasp.backends import runtime

    shared = runtime.program([sweep.point_config(tiny_spec(), {"controller.kp_pos": 0.5})], 2, False, programs)

    class Handle:  # the compiled program behind a new object, as a fresh build would be
        def __getattr__(self, name):
            return getattr(shared, name)

    handles = []

    def program(variants, *args, **kw):
        gc.collect()
        alive = [h() is not None for h in handles]
        assert not any(alive), f"a finished group's program is still held when the next is built: {alive}"
        h = Handle()
        handles.append(weakref.ref(h))
        return h

    monkeypatch.setattr(sweep.runtime, "program", program)
    spec = tiny_spec(grid=[{"key": "gait.order", "values": [["rf", "mf", "ff", "th"], ["rf", "ff", "mf", "th"]]}])
    sweep.run_sweep(spec, tmp_path / "s", progress=False)
    gc.collect()
    assert len(handles) == 2 and all(h() is None for h in handles)
