"""The README's main job runs end to end, and bad input exits 2 writing nothing."""

import json

import pytest
from presets import HOLD_BATCH, HOLD_CYCLES, HOLD_FIXED_CYCLES, HOLD_SEED, SHARED_VISITS

from mjx_regrasp.study.cli import main

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

# MJX's batching test's hold program (presets)
SMALL = ["--set", f"hold.batch={HOLD_BATCH}", "--set", f"hold.fixed_cycles={HOLD_FIXED_CYCLES}",
         "--set", f"hold.hold_cycles={HOLD_CYCLES}", "--set", f"hold.seed={HOLD_SEED}"]


def test_hold_job_prints_summary_and_writes_results(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["hold", *SMALL, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"grasp-and-hold: {HOLD_BATCH} episodes, impl=jax" in text  # auto: MJX here
    assert f"dropped 0/{HOLD_BATCH}" in text
    for f in ("th", "ff", "mf", "rf"):
        assert f in text
    result = json.loads((out / "hold.json").read_text())
    assert result["config"]["hold"]["batch"] == HOLD_BATCH
    assert result["dropped"] == [False] * HOLD_BATCH
    assert (out / "hold_summary.csv").is_file()


def test_bad_key_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["hold", "--set", "object.radius=0.02", "--out", str(out)]) == 2
    assert "unknown key object.radius" in capsys.readouterr().err
    assert not out.exists()


def test_hold_on_c_mujoco_is_refused(capsys):
    assert main(["hold", "--set", "sim.impl=mujoco"]) == 2
    assert "hold: sim.impl 'mujoco' has no grasp-and-hold rollout" in capsys.readouterr().err


def test_out_of_range_noise_exits_2(capsys):
    assert main(["hold", "--set", "noise.contact_pos_std_m=-1"]) == 2
    assert "noise.contact_pos_std_m: expected >= 0.0" in capsys.readouterr().err


def test_existing_output_directory_is_refused(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("x")
    assert main(["hold", *SMALL, "--out", str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (tmp_path / "keep.txt").read_text() == "x"


def test_episode_command_writes_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "ep"
    # the mirrored-task test's program at +5 deg, the default step (presets)
    args = ["episode", "--set", "episode.batch=2", "--set", f"gait.max_visits={SHARED_VISITS}", "--out", str(out)]
    assert main(args) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc) >= {"episodes", "mean", "counts", "config"}
    assert len(doc["episodes"]) == 2
    for key in ("dropped", "diverged", "rotation_achieved_rad", "position_error_max_m",
                "orientation_error_max_rad", "force_error_rms_n", "regrasps_completed",
                "explore_phi_gain_0", "explore_cycles_0"):
        assert key in doc["episodes"][0]
    assert doc["config"]["gait"]["max_visits"] == SHARED_VISITS
    assert (out / "trace_fig5_style.png").stat().st_size > 10_000
    assert not (tmp_path / "ep.partial").exists()
    assert "2 episodes" in capsys.readouterr().out


def test_reproduce_rejects_unknown_figure(capsys):
    import pytest

    with pytest.raises(SystemExit) as e:
        main(["reproduce", "fig9", "--out", "x"])
    assert e.value.code == 2
