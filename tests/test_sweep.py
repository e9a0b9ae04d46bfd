"""Sweep files, the chunked store, resume after a crash, and the statistics."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from mjx_regrasp import sweep
from mjx_regrasp.cli import main
from mjx_regrasp.config import ConfigError

# a short episode: one finger visit of 110 control cycles (same program as a long one, less to run)
TINY_BASE = {
    "gait": {"max_visits": 1, "fixed_cycles": 10, "settle_cycles": 20, "relax_cycles": 20, "move_cycles": 20,
             "regrip_cycles": 20},
    "explore": {"max_cycles": 20},
}
# Different vmap batch sizes reorder float32 sums in the contact solve and the dynamics
# amplifies that (measured: 2.5e-3 rad in the achieved rotation, i.e. 3 % of one 5 deg step, and
# 0.02 N in one episode's force-error RMS, for another chunk size and for a 2-device mesh alike).
# Per-episode values are therefore equal only to these tolerances in float32. Tolerances by unit:
CHUNK_ATOL = {"_rad": 5e-3, "_m": 2e-4, "_n": 5e-2}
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


def _spec(**kw):
    d = {"name": "t", "base": TINY_BASE, "episodes_per_point": 3, "seed": 1, "chunk_size": 2,
         "grid": [{"key": "controller.kp_pos", "values": [0.5, 0.8]}]}
    d.update(kw)
    return sweep.parse_sweep(d)


def test_points_grid_and_random_are_deterministic():
    spec = sweep.parse_sweep({"grid": [{"key": "controller.kp_pos", "values": [0.4, 0.8]},
                                       {"key": "noise.force_std_n", "values": [0.1, 0.2, 0.3]}],
                              "random": {"samples": 2, "axes": [{"key": "explore.eta", "low": 1e-5, "high": 1e-3,
                                                                 "log": True}]}})
    pts = sweep.points(spec)
    assert len(pts) == 2 * 3 * 2
    assert pts == sweep.points(spec)
    assert all(1e-5 <= p["explore.eta"] <= 1e-3 for p in pts)
    groups, chunks = sweep.plan_chunks(spec, pts)
    assert len(groups) == 1  # gains, noise and eta are traced: one compile
    spec = sweep.parse_sweep({"grid": [{"key": "explore.max_cycles", "values": [20, 40]},
                                       {"key": "object.mass_kg", "values": [0.03, 0.06]}]})
    groups, _ = sweep.plan_chunks(spec, sweep.points(spec))
    assert groups == [[0, 1], [2, 3]]  # N_max sets the schedule: one compile per value; mass is batched


def test_auto_chunk_size_follows_the_device_and_a_resumed_store_keeps_its_plan():
    auto = _spec(chunk_size="auto")
    assert sweep.resolve_chunk_size(auto, {}, "gpu", 2) == 2 * sweep.AUTO_CHUNK["gpu"]
    assert sweep.resolve_chunk_size(auto, {}, "cpu", 1) == sweep.AUTO_CHUNK["cpu"]
    assert sweep.resolve_chunk_size(auto, {"chunk_size_resolved": 3}, "gpu", 1) == 3  # chunk files named by 3
    assert sweep.resolve_chunk_size(_spec(chunk_size=5), {"chunk_size_resolved": 3}, "gpu", 1) == 5
    with pytest.raises(ConfigError, match="resolved first"):
        sweep.plan_chunks(auto, sweep.points(auto))
    _, chunks = sweep.plan_chunks(auto, sweep.points(auto), chunk_size=4)
    assert [len(c.episodes) for c in chunks] == [4, 2]  # 2 points x 3 episodes, one group


@pytest.mark.parametrize("data, fragment", [
    ({"grid": [{"key": "controller.kp_pos", "values": []}]}, "values must be a non-empty list"),
    ({"grid": [{"key": "controller.kpos", "values": [1.0]}]}, "unknown key controller.kpos"),
    ({"grid": [{"key": "kp_pos", "values": [1.0]}]}, "must be section.field"),
    ({"chunk_size": 0}, "chunk_size: expected >= 1"),
    ({"chunk_size": "big"}, 'chunk_size: expected an integer >= 1 or "auto"'),
    ({"episodes_per_point": 0}, "episodes_per_point: expected >= 1"),
    ({"episodes": 3}, "unknown sweep key episodes"),
    ({"random": {"samples": 2, "axes": [{"key": "noise.force_std_n", "low": 0.3, "high": 0.1}]}}, "low < high"),
    ({"base": {"noise": {"force_std_n": -1.0}}}, "noise.force_std_n: expected >= 0.0"),
])
def test_bad_sweep_files_name_the_key(data, fragment):
    with pytest.raises(ConfigError, match=fragment):
        sweep.parse_sweep(data)


@pytest.mark.parametrize("key, values, fragment", [
    ("explore.smoothing", "[0.5, 1.0]", "explore.smoothing: expected < 1.0"),
    ("noise.contact_pos_std_m", "[0.001, -0.001]", "noise.contact_pos_std_m: expected >= 0.0"),
])
def test_out_of_range_axis_value_exits_2_and_writes_nothing(tmp_path, capsys, key, values, fragment):
    f = tmp_path / "s.toml"
    f.write_text(f'[[grid]]\nkey = "{key}"\nvalues = {values}\n')
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--out", str(out)]) == 2
    assert fragment in capsys.readouterr().err
    assert not out.exists()


def test_wilson_and_t_intervals_match_closed_forms():
    k, n, z = 7, 20, 1.959963984540054
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    lo, hi = sweep.wilson_interval(k, n)
    assert lo == pytest.approx(centre - half, rel=1e-9) and hi == pytest.approx(centre + half, rel=1e-9)
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    m, lo, hi = sweep.mean_interval(x)
    t4 = 2.7764451051977987  # t_{0.975, 4}
    se = x.std(ddof=1) / math.sqrt(5)
    assert (m, lo, hi) == pytest.approx((x.mean(), x.mean() - t4 * se, x.mean() + t4 * se), rel=1e-9)


def test_summary_counts_drops_and_excludes_them_from_means():
    df = pd.DataFrame({"point": [0, 0, 0, 0], "episode": [0, 1, 2, 3], "seed": 0, "controller.kp_pos": 0.5,
                       "dropped": [False, False, True, False], "diverged": [False, False, False, True],
                       "meets_bounds": [True, False, False, False],
                       "position_error_max_m": [1e-4, 3e-4, 5.0, np.nan]})
    s = sweep.summarize(df, ["controller.kp_pos"]).iloc[0]
    assert (s["n"], s["held"], s["dropped"], s["diverged"]) == (4, 2, 1, 1)
    assert s["position_error_max_m_mean"] == pytest.approx(2e-4)
    assert s["success_rate"] == pytest.approx(0.25)
    assert s["drop_rate"] == pytest.approx(0.25)
    assert (s["drop_ci_low"], s["drop_ci_high"]) == pytest.approx(sweep.wilson_interval(1, 4), rel=1e-12)


@pytest.fixture(scope="module")
def programs():
    """Compiled episode programs shared by this module's sweeps (run_sweep's `programs`)."""
    return {}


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


def test_program_key_changes_with_the_program_only():
    """Reused programs must be the same program: traced values do not change the key; a
    static key, a model variant (and its order), the seed, the chunk shape or devices do."""

    def key(padded=2, n_dev=1, **kw):
        spec = _spec(**kw)
        pts = sweep.points(spec)
        cfgs = [sweep.point_config(spec, p) for p in pts]
        return sweep.program_key(cfgs, pts, list(range(len(pts))), padded, n_dev)

    ref = key()
    assert key(grid=[{"key": "controller.kp_pos", "values": [0.3, 0.9]}]) == ref  # traced
    assert key(grid=[{"key": "noise.force_std_n", "values": [0.0, 0.2]}]) == ref  # traced
    assert key(base=TINY_BASE | {"gait": TINY_BASE["gait"] | {"move_cycles": 21}}) != ref
    assert key(base=TINY_BASE | {"explore": {"max_cycles": 21}}) != ref  # explore, but static
    assert key(grid=[{"key": "object.mass_kg", "values": [0.04, 0.05]}]) != ref  # model variants
    assert key(grid=[{"key": "object.mass_kg", "values": [0.05, 0.04]}]) != key(
        grid=[{"key": "object.mass_kg", "values": [0.04, 0.05]}])  # their order (stack rows)
    assert key(seed=3) != ref  # episode keys are folded from the seed inside the program
    assert key(padded=4) != ref and key(n_dev=2) != ref


def test_every_traced_config_field_reaches_the_program_as_an_array():
    """Points of one group (and programs reused by program_key) share a compiled program, so
    every field of a traced section must be an input of it, not a constant baked into it."""
    import dataclasses

    from mjx_regrasp.config import ControllerConfig, ExplorationConfig, NoiseConfig
    from mjx_regrasp.controller import ControllerParams
    from mjx_regrasp.exploration import ExploreParams
    from mjx_regrasp.sensors import NoiseParams

    arrays = {"controller": set(ControllerParams._fields), "noise": set(NoiseParams._fields),
              "explore": set(ExploreParams._fields) | {"objective"}}  # objective -> objective_id
    for section, cls in (("controller", ControllerConfig), ("noise", NoiseConfig), ("explore", ExplorationConfig)):
        for f in dataclasses.fields(cls):
            key = f"{section}.{f.name}"
            if f.name.startswith("_") or not sweep.is_traced(key):
                continue
            assert f.name in arrays[section], f"{key} is treated as traced but is not in the params arrays"


def test_the_sweep_seed_seeds_every_episode_and_is_set_only_there():
    spec = _spec(seed=7)
    assert all(sweep.point_config(spec, p).episode.seed == 7 for p in sweep.points(spec))
    with pytest.raises(ConfigError, match="base.episode.seed"):
        _spec(base=TINY_BASE | {"episode": {"seed": 3}})
    with pytest.raises(ConfigError, match=r"grid\[0\]: episode.seed cannot be an axis"):
        _spec(grid=[{"key": "episode.seed", "values": [0, 1]}])


def test_results_do_not_depend_on_chunk_size(tmp_path, reference_run):
    ref, _ = reference_run
    out = tmp_path / "store"
    sweep.run_sweep(_spec(chunk_size=3), out, progress=False)
    got = pd.read_parquet(out / "episodes.parquet")
    _assert_equivalent(got, ref)


def test_sigkill_then_resume(tmp_path, reference_run):
    ref, _ = reference_run
    f = tmp_path / "s.toml"
    import tomli_w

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


@pytest.mark.parametrize("name", ["smoke", "gains", "thresholds", "noise", "paper", "tracking"])
def test_shipped_sweep_files_parse_and_validate(name):
    from pathlib import Path

    spec = sweep.load_sweep(Path(__file__).resolve().parent.parent / "sweeps" / f"{name}.toml")
    pts = sweep.points(spec)
    assert pts and all(sweep.point_config(spec, p) for p in pts)
    if name == "paper":
        assert spec.episodes_per_point * len(pts) >= 1000


def test_plot_writes_one_figure_per_axis(reference_run, tmp_path):
    from mjx_regrasp.plots import plot_sweep

    _, out = reference_run
    paths = plot_sweep(out, tmp_path)
    assert [p.name for p in paths] == ["vs_controller_kp_pos.png"] and paths[0].stat().st_size > 20_000


def test_model_and_explore_fields_share_one_compile_and_agree_with_the_plain_path(tmp_path, reference_run):
    """object.* axes are batched (stacked mjx.Model leaves, each episode its own grasp) and
    explore.eta is traced: one compile group. The default point equals the plain sweep's
    kp_pos = 0.8 point (same config, other code path) to the chunk tolerances; another radius
    or eta changes the episodes (identical inputs in one vmap would give identical lanes)."""
    ref, _ = reference_run
    grid = [{"key": "object.radius_m", "values": [0.025, 0.026]}, {"key": "explore.eta", "values": [5e-5, 1e-3]}]
    out = tmp_path / "store"
    sweep.run_sweep(_spec(grid=grid, chunk_size=12), out, progress=False)
    assert json.loads((out / "manifest.json").read_text())["compile_groups"] == 1
    got = pd.read_parquet(out / "episodes.parquet")
    default = got[got["point"] == 0].drop(columns=["object.radius_m", "explore.eta"]).reset_index(drop=True)
    plain = ref[ref["controller.kp_pos"] == 0.8].drop(columns=["controller.kp_pos"]).reset_index(drop=True)
    _assert_equivalent(default, plain.assign(point=0))
    lane = lambda p, c: got.loc[got["point"] == p, c].to_numpy()  # noqa: E731
    assert not np.array_equal(lane(0, "force_error_rms_n"), lane(2, "force_error_rms_n"))  # radius 0.026
    assert not np.array_equal(lane(0, "explore_phi_gain_0"), lane(1, "explore_phi_gain_0"))  # eta 1e-3


def test_two_devices_shard_the_episodes_and_agree_with_one(tmp_path, reference_run):
    """XLA_FLAGS=--xla_force_host_platform_device_count=2: the chunk's episode axis is split
    over a 2-device mesh. Same episodes and flags; values within the chunk-size tolerances
    (each device runs a smaller float32 batch)."""
    import tomli_w

    ref, _ = reference_run
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(_spec().as_dict() | {"random": {}}).replace("[random]\n", ""))
    out = tmp_path / "store"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, "-m", "mjx_regrasp.cli", "sweep", str(f), "--out", str(out), "--no-progress"],
                   env=env, check=True, capture_output=True)
    assert json.loads((out / "manifest.json").read_text())["devices"] == 2
    got = pd.read_parquet(out / "episodes.parquet")
    _assert_equivalent(got, ref)
