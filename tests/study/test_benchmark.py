"""The benchmark (study/benchmark.py, sweeps/benchmark.toml): its report on a known table
(counts and Wilson intervals per stratum; no-grasp episodes counted apart from held), and
a tiny run end to end on C MuJoCo: episodes of different shapes, steps and cycles (a drawn
static value: its own compile group) in one store, every drawn value with its row, one
episode re-run exactly from the store."""

import json

import numpy as np
import pandas as pd
import pytest

from mjx_regrasp.config import config_from_dict
from mjx_regrasp.study import benchmark, experiments, stats
from mjx_regrasp.study.cli import main
from mjx_regrasp.study.sweep_spec import load_sweep
from mjx_regrasp.world import randomize, render


def _episodes():
    """Eight episodes: two no-grasp, one dropped, five held of which three within bounds."""
    return pd.DataFrame({
        "no_grasp": [True, True, False, False, False, False, False, False],
        "dropped": [False, False, True, False, False, False, False, False],
        "diverged": [False] * 8,
        "meets_bounds": [False, False, False, True, True, True, False, False],
        "randomize.object.shape": ["egg", "egg", "sphere", "sphere", "sphere", "egg", "egg", "sphere"],
        "randomize.gait.rotation_step_rad": np.radians([3.0, -3.0, 5.0, -5.0, 9.0, -9.0, 3.0, -7.0]),
        "randomize.gait.cycles": [1, 1, 2, 1, 5, 1, 6, 1],
    })


def test_strata_count_each_band_with_wilson_intervals():
    table = benchmark.strata(_episodes())
    overall = table.iloc[0]
    assert (overall["n"], overall["n_grasped"]) == (8, 6)
    assert overall["held"] == pytest.approx(5 / 6) and overall["within_bounds"] == pytest.approx(3 / 6)
    assert overall["no_grasp"] == pytest.approx(2 / 8)
    assert (overall["held_ci_low"], overall["held_ci_high"]) == pytest.approx(stats.wilson_interval(5, 6))
    by = {(r.stratum, r.band): r for r in table.itertuples()}
    assert by[("shape", "egg")].n == 4 and by[("shape", "egg")].held == pytest.approx(1.0)
    assert by[("shape", "sphere")].held == pytest.approx(3 / 4)
    assert by[("step sign", "negative")].n == 4 and by[("step sign", "positive")].n == 4
    assert by[("step size (deg)", "[2.0, 4.0)")].n == 3 and by[("step size (deg)", "[8.0, 10.0)")].n == 2
    assert by[("gait cycles", "[1, 2)")].n == 5 and by[("gait cycles", "[4, 7)")].n == 2
    one = benchmark.strata(benchmark.one_cycle(_episodes())).iloc[0]
    assert one["n"] == 5 and one["n_grasped"] == 3 and one["within_bounds"] == pytest.approx(2 / 3)


def test_the_shipped_benchmark_draws_what_its_header_says():
    spec = load_sweep(benchmark.BENCHMARK_FILE)
    keys = {a.key: a for a in spec.randomize}
    assert set(keys["object.shape"].choices) == {"sphere", "ellipsoid", "capsule", "cylinder", "egg"}
    assert (keys["object.extent_m"].low, keys["object.extent_m"].high) == (0.03, 0.07)
    step = keys["gait.rotation_step_rad"]
    assert step.signed and np.degrees(step.high) == pytest.approx(10)
    assert (keys["gait.cycles"].low, keys["gait.cycles"].high) == (1, 6) and keys["gait.cycles"].integer
    assert spec.base == {} and spec.seed == 1  # the defaults, on the validation seed
    drawn = randomize.draw(spec.randomize, spec.seed, range(spec.episodes_per_point))
    cfgs = [randomize.episode_config(config_from_dict({}), spec.randomize, row, "test") for row in drawn]
    extents = np.array([2 * max(c.object.half_extents_m) for c in cfgs])
    assert extents.min() >= 0.03 and extents.max() <= 0.07
    assert {c.object.shape for c in cfgs} == set(keys["object.shape"].choices)


TINY_BENCH = """
name = "benchmark"
episodes_per_point = 6
seed = 1
chunk_size = 4
[base]
sim = {{ impl = "mujoco" }}
[base.gait]
max_visits = 1
fixed_cycles = 10
settle_cycles = 20
relax_cycles = 20
move_cycles = 20
return_cycles = 20
regrip_cycles = 20
[base.explore]
max_cycles = 20
[randomize]
"object.shape" = {{ choices = ["sphere", "ellipsoid", "egg"] }}
"object.extent_m" = {{ low = 0.04, high = 0.055 }}
"object.aspect" = {{ low = 1.0, high = 1.3 }}
"object.mass_kg" = {{ low = 0.03, high = 0.1, log = true }}
"gait.rotation_step_rad" = {{ low = 0.035, high = 0.09, signed = true }}
"gait.cycles" = {{ low = 1, high = 2, integer = true }}
"noise.object_pos_std_m" = {{ low = 0.0, high = 0.002 }}
"noise.vision_latency_cycles" = {{ low = 0, high = 5, integer = true }}
"""


@pytest.mark.slow
def test_a_tiny_benchmark_runs_reports_and_reruns_an_episode_exactly(tmp_path, capsys):
    f = tmp_path / "bench.toml"
    f.write_text(TINY_BENCH.replace("{{", "{").replace("}}", "}"))
    out = tmp_path / "store"
    assert main(["benchmark", "--file", str(f), "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "stratum" in printed and "worst stratum" in printed
    e = pd.read_parquet(out / "episodes.parquet")
    spec = load_sweep(f)
    drawn = randomize.draw(spec.randomize, 1, range(6))
    for j, a in enumerate(spec.randomize):  # every drawn value with its row
        assert list(e[f"randomize.{a.key}"]) == list(drawn[:, j]), a.key
    manifest = json.loads((out / "manifest.json").read_text())
    cycles = drawn[:, [a.key for a in spec.randomize].index("gait.cycles")]
    # C MuJoCo: every shape and latency (traced) in one program per cycle count
    assert manifest["compile_groups"] == len(set(cycles)) == 2
    assert len(set(drawn[:, [a.key for a in spec.randomize].index("noise.vision_latency_cycles")])) > 1
    table = pd.read_csv(out / "strata.csv")
    assert table.loc[0, "n"] == 6 and (out / "strata.png").is_file()
    doc = json.loads((out / "benchmark.json").read_text())
    assert doc["episodes"] == 6 and doc["overall"]["n"] == 6
    ran = e.index[~e["no_grasp"]]
    i = int(ran[-1])
    (tmp_path / "again").mkdir()
    # with the qpos log, as notebooks/benchmark.ipynb re-runs its worst episode (one program for both)
    rerun = experiments.rerun_store_episode(out, 0, int(e.loc[i, "episode"]), tmp_path / "again",
                                            overrides=["episode.log_qpos=true"])
    assert rerun["matches_store"] is True
    assert (tmp_path / "again" / render.LOG_FILE).is_file()
