"""A hostile user's probes on tiny runs (C MuJoCo, the CPU default): every one is a clear
error with exit 2 and nothing written, or a result that cannot be the wrong one."""

import json
import shutil

import pandas as pd
import pytest
import tomli_w
from presets import SHARED_VISITS, TINY, tiny_spec

from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import store, sweep
from mjx_regrasp.study.cli import main
from mjx_regrasp.world import scene
from mjx_regrasp.world.grasp_synthesis import GraspError

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

TINY_C = [x for t in TINY if not t.startswith("sim.impl") for x in ("--set", t)] + ["--set", "sim.impl=mujoco"]


def _sweep_file(tmp_path, **kw):
    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(tiny_spec(**kw).as_dict() | {"random": {}}).replace("[random]\n", ""))
    return f


def _copy_store(sweep_reference, tmp_path):
    _, ref_dir = sweep_reference
    out = tmp_path / "store"
    shutil.copytree(ref_dir, out)
    return out


def test_a_killed_runs_leftover_is_never_published(tmp_path, capsys):
    """A `DIR.partial` of an earlier, killed run (here holding a stale log) is not reused:
    the episode command stages in a folder of its own and publishes only its own files."""
    out = tmp_path / "ep"
    stale = tmp_path / "ep.partial"
    stale.mkdir()
    (stale / "log.npz").write_text("stale")
    # the CLI episode command's program (presets.SHARED_VISITS)
    args = ["episode", "--set", "episode.batch=2", "--set", f"gait.max_visits={SHARED_VISITS}", "--out", str(out)]
    assert main(args) == 0
    assert (out / "metrics.json").is_file() and not (out / "log.npz").exists()
    doc = json.loads((out / "metrics.json").read_text(), parse_constant=lambda t: pytest.fail(f"JSON token {t}"))
    assert len(doc["episodes"]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep", "ep.partial"]  # no staging folder left


def test_an_object_without_a_grasp_leaves_nothing(tmp_path, capsys, monkeypatch):
    """The refusal's path through the CLI: exit 2, the reason, no folder. Grasp synthesis is
    made to refuse at once (a real miss of the search, tests/world/test_grasp_synthesis.py,
    takes 10-35 s on 2 cores)."""
    def grasp_for(cfg, path=None):
        raise GraspError(f"no contact pattern holds the {cfg.object.shape} (test)")

    monkeypatch.setattr(scene, "grasp_for", grasp_for)
    out = tmp_path / "ep"
    args = ["episode", *TINY_C, "--set", "object.shape=cylinder", "--set", "object.half_extents_m=[0.03,0.03,0.03]",
            "--out", str(out)]
    assert main(args) == 2
    assert "no contact pattern holds the cylinder (test)" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_plot_checks_every_trace_before_drawing(tmp_path, sweep_reference, capsys):
    out = _copy_store(sweep_reference, tmp_path)
    for bad, says in (("0:99", "episode 99"), ("5:0", "point 5"), ("x", "POINT:EPISODE")):
        assert main(["plot", str(out), "--trace", bad]) == 2
        assert says in capsys.readouterr().err
        assert not (out / "plots").exists()  # nothing drawn


def test_sizes_beyond_this_machine_are_refused_up_front(tmp_path, capsys):
    f = _sweep_file(tmp_path)
    out = tmp_path / "big"
    assert main(["sweep", str(f), "--out", str(out), "--set", "episodes_per_point=1000000000"]) == 2
    err = capsys.readouterr().err
    assert "2,000,000,000 episodes" in err and "GiB" in err and "episodes_per_point" in err
    assert not out.exists()
    assert main(["episode", *TINY_C, "--set", "episode.batch=10000000", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "episode.batch=10000000" in err and "at most" in err and "chunk_size" in err
    assert not (tmp_path / "e").exists()


def test_a_chunk_short_of_rows_publishes_no_summary_and_resume_repairs_it(tmp_path, sweep_reference, programs):
    ref, _ = sweep_reference
    out = _copy_store(sweep_reference, tmp_path)
    for f in ("episodes.parquet", "summary.parquet", "summary.csv"):
        (out / f).unlink()
    chunk = sorted((out / "chunks").glob("g*.parquet"))[0]
    pd.read_parquet(chunk).iloc[:-1].to_parquet(chunk, index=False)  # a row lost
    with pytest.raises(ConfigError, match="hold 5 episode rows .* the sweep has 6"):
        sweep.finalize(out, ["controller.kp_pos"], 2, 3)
    assert not (out / "summary.csv").exists()
    sweep.run_sweep(tiny_spec(), out, resume=True, progress=False, programs=programs)  # its digest: recomputed
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref, check_exact=True)


def test_a_truncated_chunk_is_recomputed_on_resume(tmp_path, sweep_reference, capsys):
    ref, _ = sweep_reference
    out = _copy_store(sweep_reference, tmp_path)
    chunk = sorted((out / "chunks").glob("g*.parquet"))[1]
    chunk.write_bytes(chunk.read_bytes()[:100])
    assert main(["sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--resume", "--no-progress"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), ref, check_exact=True)


def test_a_truncated_manifest_and_a_second_writer_are_refused(tmp_path, sweep_reference, capsys):
    out = _copy_store(sweep_reference, tmp_path)
    f = _sweep_file(tmp_path)
    with store.locked(out):
        assert main(["sweep", str(f), "--out", str(out), "--resume", "--no-progress"]) == 2
        assert "is being written by pid" in capsys.readouterr().err
    text = (out / "manifest.json").read_text()
    (out / "manifest.json").write_text(text[: len(text) // 2])
    assert main(["sweep", str(f), "--out", str(out), "--resume", "--no-progress"]) == 2
    assert "unreadable" in capsys.readouterr().err


def test_bad_files_and_folders_exit_2_without_a_traceback(tmp_path, capsys):
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00\x81" * 16)
    f = _sweep_file(tmp_path)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    probes = [
        (["episode", "--config", str(binary), "--out", str(tmp_path / "o1")], "not a text (UTF-8) TOML file"),
        (["episode", "--config", str(tmp_path), "--out", str(tmp_path / "o2")], "is a folder; expected a TOML file"),
        (["sweep", str(f), "--out", str(a_file)], "is a file"),
        (["episode", *TINY_C, "--out", str(a_file)], "is a file"),
        (["sweep", str(f), "--config", str(binary), "--out", str(tmp_path / "o3")], "not a text (UTF-8)"),
        (["episode", "--from-store", str(tmp_path), "--out", str(tmp_path / "o4")], "--point P and --episode N"),
        (["reproduce", "fig5", "--only", "fig6", "--out", str(tmp_path / "o5")], "--only goes with 'all'"),
    ]
    for args, says in probes:
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert says in err and "Traceback" not in err, (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "b.toml", "s.toml"]


def test_duplicate_grid_values_and_a_base_config_file(tmp_path, capsys):
    doc = tiny_spec().as_dict() | {"random": {}}
    doc["grid"] = [{"key": "controller.kp_pos", "values": [0.5, 0.5]}]
    f = tmp_path / "dup.toml"
    f.write_text(tomli_w.dumps(doc).replace("[random]\n", ""))
    assert main(["sweep", str(f), "--out", str(tmp_path / "d")]) == 2
    assert "0.5 appears twice" in capsys.readouterr().err
    cfg = tmp_path / "base.toml"
    cfg.write_text("[noise]\nforce_std_n = 0.2\n")
    from mjx_regrasp.study.sweep_spec import load_sweep

    spec = load_sweep(_sweep_file(tmp_path), base_config=cfg)
    assert spec.base["noise"]["force_std_n"] == 0.2 and spec.base["sim"]["impl"] == "mujoco"
