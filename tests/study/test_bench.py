"""`mjx-regrasp bench` (bench.py): every mode measures and the results file has the promised
rows (speed itself is measured by the benchmark, never asserted in a test)."""

import json

import pytest
from presets import TINY

from mjx_regrasp.backends import c_mujoco
from mjx_regrasp.config import ConfigError, load_config
from mjx_regrasp.study import bench
from mjx_regrasp.study.cli import main

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

ROW_KEYS = {"mode", "impl", "batch", "steps_per_s", "episodes_per_s", "compile_s", "peak_memory_bytes", "device",
            "commit"}


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    """The command line: the closed loop on C MuJoCo (an MJX closed loop is the sweep's own
    program, runtime.py, compiled by the sweep tests), the MJX-JAX ceiling and replay, C
    MuJoCo's open loop; the ceiling on C MuJoCo, which it cannot run: a note, and the other
    rows kept."""
    found = []
    for modes, impl in ((["ceiling", "closed_loop", "mujoco_rollout"], "mujoco"), (["ceiling", "replay"], "jax")):
        out = tmp_path_factory.mktemp("bench")
        args = ["bench", "--mode", *modes, "--impl", impl, "--batch", "2", "--out", str(out)]
        for o in TINY:
            args += ["--set", o]
        assert main(args) == 0
        (path,) = out.glob("*.json")
        found += json.loads(path.read_text())["rows"]
    return found


def test_every_mode_writes_a_row_with_the_promised_fields(rows):
    assert [(r["mode"], r["impl"]) for r in rows] == [("ceiling", "mujoco"), ("closed_loop", "mujoco"),
                                                      ("mujoco_rollout", "mujoco"), ("ceiling", "jax"),
                                                      ("replay", "jax")]
    skipped, measured = rows[0], rows[1:]
    assert "needs an MJX impl" in skipped["skipped"] and "steps_per_s" not in skipped
    for r in measured:
        assert ROW_KEYS <= set(r) and r["steps_per_s"] > 0 and r["batch"] == 2
        assert r["steps_per_s"] == pytest.approx(r["episodes_per_s"] * r["cycles"] * r["substeps"])
    assert "skipped: needs an MJX impl" in bench.table(rows)
    split = rows[1]["split_s"]  # C MuJoCo's closed loop: its loop time by stage of the cycle
    assert tuple(split) == c_mujoco.STAGES and min(split.values()) >= 0 and sum(split.values()) > 0
    assert "of mujoco.rollout's open loop" in bench.table(rows) and "loop time by stage: targets" in bench.table(rows)


def test_replay_steps_the_closed_loops_own_physics(rows):
    """`replay` is the closed loop's physics without its controller: the servo targets the loop
    sent, stepped again from the same start, end where the loop ended (another program, so to
    float tolerance; the ceiling's held targets end more than 1e-2 of qpos from the loop's end)."""
    replay = rows[-1]
    assert replay["mode"] == "replay" and replay["replay_qpos_gap"] < 1e-4


def test_modes_that_need_mjx_are_named_on_c_mujoco():
    with pytest.raises(ConfigError, match="mode 'ceiling' needs an MJX impl"):
        bench.bench_mjx(load_config(overrides=TINY + ["sim.impl=mujoco"]), "ceiling", 2)


def test_bad_requests_are_named():
    with pytest.raises(ConfigError, match="unknown mode 'fast'"):
        bench.run_bench(load_config(), ["fast"], ["jax"], [2])
    with pytest.raises(ConfigError, match="batches must be >= 1"):
        bench.run_bench(load_config(), ["ceiling"], ["jax"], [0])


def test_a_second_run_the_same_day_adds_its_rows(tmp_path):
    """Two bench commands into one --out: the day's file keeps both runs' rows, each with its
    own overrides; one run's progress saves replace that run's rows, not the other's."""
    row = {"mode": "ceiling", "impl": "jax", "batch": 2, "steps_per_s": 1.0}
    bench.write_results([row], ["a=1"], tmp_path, run_id="r1")
    bench.write_results([row], ["a=1"], tmp_path, run_id="r1")  # r1's progress save
    bench.write_results([row, {**row, "batch": 4}], ["b=2"], tmp_path, run_id="r2")
    (path,) = tmp_path.glob("*.json")
    rows = json.loads(path.read_text())["rows"]
    assert [(r["run"], r["batch"], r["overrides"]) for r in rows] == [("r1", 2, ["a=1"]), ("r2", 2, ["b=2"]),
                                                                      ("r2", 4, ["b=2"])]
    path.write_text("not json")
    with pytest.raises(ConfigError, match="not a bench results file"):
        bench.write_results([row], [], tmp_path, run_id="r3")
