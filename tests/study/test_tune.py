"""`mjx-regrasp tune` (study/tune.py): the ES + optax path converges on a quadratic with a
known optimum, its reparameterisation keeps every candidate within bounds, its ranks see
order not scale, a run checkpoints and resumes to the same state; on a tiny episode batch
(C MuJoCo) it runs, resumes an interrupted iteration bit-identically and validates against
the defaults; bad files are refused with exit code 2 and nothing written."""

import json

import numpy as np
import pandas as pd
import pytest
import tomli_w
from presets import TINY_C_BASE

from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import tune
from mjx_regrasp.study.cli import main

QUADRATIC = {"name": "q", "iterations": 60, "pairs": 8, "episodes": 1, "sigma": 0.3, "learning_rate": 0.1,
             "validation_episodes": 0,
             "params": [{"key": "controller.grip_force_n", "low": 0.5, "high": 5.0, "log": True},
                        {"key": "controller.kp_pos", "low": 0.1, "high": 1.0},
                        {"key": "explore.eta", "low": 1e-5, "high": 1e-3, "log": True}]}
OPTIMUM = np.array([3.3, 0.35, 2e-4])


def _spec(tmp_path, data=QUADRATIC, overrides=()):
    return tune.parse_tune(data, tmp_path, overrides)


def _quadratic(spec):
    """Fitness: minus the squared distance to OPTIMUM in each key's search coordinate."""
    def coord(xs):
        return np.stack([np.log(xs[:, i]) if p.log else xs[:, i] for i, p in enumerate(spec.params)], axis=1)

    def evaluate(i, xs):
        d = coord(xs) - coord(OPTIMUM[None])
        f = -np.sum(d**2, axis=1)
        return f, {"score_centre_ci_low": f[0], "score_centre_ci_high": f[0]}

    return evaluate


def _state(out):
    doc = json.loads((out / "state.json").read_text())
    for row in doc["history"]:
        row.pop("wall_s")
    return doc


def test_values_stay_within_bounds_and_invert():
    p = tune.Param("controller.kp_pos", 0.1, 1.0)
    z = np.linspace(-50, 50, 101)
    v = np.asarray(p.value(z))
    assert (v > 0.1).all() and (v < 1.0).all() and (np.diff(v) >= 0).all()
    q = tune.Param("explore.eta", 1e-5, 1e-3, log=True)
    for x in (2e-5, 1e-4, 9e-4):
        assert float(q.value(q.coordinate(x))) == pytest.approx(x, rel=1e-5)


def test_centred_ranks_see_order_not_scale():
    a = tune.centred_ranks(np.array([0.1, 5.0, -3.0, 2.0]))
    b = tune.centred_ranks(np.array([1e-6, 1e6, -1e6, 3.0]))
    assert np.array_equal(a, b) and a.min() == -0.5 and a.max() == 0.5 and a.sum() == pytest.approx(0.0)


def test_es_with_adam_converges_on_a_quadratic(tmp_path):
    spec = _spec(tmp_path)
    start = tune.values(spec, tune.initial_state(spec).z[None])[0]
    state = tune.optimise(spec, tmp_path / "run", _quadratic(spec), progress=False)
    final = tune.values(spec, state.z[None])[0]
    for i, p in enumerate(spec.params):
        f = np.log if p.log else (lambda x: x)
        span = f(p.high) - f(p.low)
        assert abs(f(final[i]) - f(OPTIMUM[i])) < 0.05 * span, (p.key, start[i], final[i])
    history = pd.read_csv(tmp_path / "run" / "history.csv")
    assert len(history) == spec.iterations and history["fitness_centre"].iloc[-1] > history["fitness_centre"].iloc[0]


def test_an_interrupted_run_resumes_to_the_same_state(tmp_path):
    spec = _spec(tmp_path, overrides=["iterations=5"])
    tune.optimise(spec, tmp_path / "a", _quadratic(spec), progress=False)

    def stop(i):
        if i == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.optimise(spec, tmp_path / "b", _quadratic(spec), progress=False, after_iteration=stop)
    assert _state(tmp_path / "b")["iteration"] == 2
    with pytest.raises(ConfigError, match="--resume"):
        tune.optimise(spec, tmp_path / "b", _quadratic(spec), progress=False)
    other = _spec(tmp_path, overrides=["iterations=5", "sigma=0.2"])
    with pytest.raises(ConfigError, match="different tune"):
        tune.optimise(other, tmp_path / "b", _quadratic(other), resume=True, progress=False)
    tune.optimise(spec, tmp_path / "b", _quadratic(spec), resume=True, progress=False)
    assert _state(tmp_path / "a") == _state(tmp_path / "b")


def test_episode_scores_count_held_bounds_and_capped_errors():
    episodes = pd.DataFrame({"no_grasp": [False, False, False, True], "dropped": [False, False, True, False],
                             "diverged": [False] * 4, "meets_bounds": [True, False, False, False],
                             "position_error_max_m": [5e-4, 2e-3, np.nan, np.nan],
                             "orientation_error_max_rad": [0.005, 0.1, np.nan, np.nan]})
    s = tune.episode_score(episodes, tune.Score(), 1e-3, 0.01)
    assert list(s.index) == [0, 1, 2]  # no grasp: left out
    assert s[0] == pytest.approx(2.0 - 0.5 * 0.5 * (0.5 / 4 + 0.5 / 4))
    assert s[1] == pytest.approx(1.0 - 0.5 * 0.5 * (2 / 4 + 1.0))  # the rotation error is capped
    assert s[2] == pytest.approx(-0.5)  # lost: no reward, the whole error


@pytest.mark.parametrize("change, message", [
    ({"params": [{"key": "gait.cycles", "low": 1, "high": 4}]}, "not a traced key"),
    ({"params": [{"key": "noise.force_std_n", "low": 0.01, "high": 1.0}]}, "not a traced key"),
    ({"params": [{"key": "explore.update_every", "low": 2, "high": 40}]}, "integer or choice"),
    ({"params": [{"key": "controller.kp_pos", "low": 0.9, "high": 1.0}]}, "strictly between"),
    ({"params": [{"key": "controller.kp_pos", "low": 0.5, "high": 3.0}]}, "bound 3.0"),
    ({"pairs": 0}, "pairs: expected an integer >= 1"),
    ({"seed": 1}, "validation seed"),
    ({"colour": "red"}, "unknown tune key colour"),
])
def test_bad_tune_files_are_refused(tmp_path, change, message):
    with pytest.raises(ConfigError, match=message):
        _spec(tmp_path, QUADRATIC | change)


def test_the_cli_refuses_a_bad_file_with_exit_2_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text(tomli_w.dumps(QUADRATIC | {"params": [{"key": "controller.kp_pos", "low": 2.0, "high": 1.0}]}))
    assert main(["tune", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "params[0] (controller.kp_pos): expected numbers low < high" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_the_shipped_tune_file_tunes_traced_controller_values_over_the_benchmark():
    spec = tune.load_tune(tune.BENCHMARK_FILE.parent / "tune.toml")
    assert spec.distribution.name == "benchmark" and spec.seed == 0 and spec.distribution.seed == 1
    assert all(v > p.low and v < p.high for p, v in zip(spec.params, tune.default_values(spec)))


DIST = {"name": "d", "episodes_per_point": 1, "seed": 1, "chunk_size": 3, "base": TINY_C_BASE,
        "randomize": {"object.mass_kg": {"low": 0.03, "high": 0.1, "log": True},
                      "noise.object_pos_std_m": {"low": 0.0, "high": 0.002}}}
TINY_TUNE = {"name": "tiny", "distribution": "dist.toml", "iterations": 2, "pairs": 1, "episodes": 2,
             "sigma": 0.5, "learning_rate": 0.3, "validation_episodes": 2,
             "params": [{"key": "controller.kp_pos", "low": 0.3, "high": 1.0},
                        {"key": "controller.grip_force_n", "low": 1.0, "high": 4.0, "log": True}]}


@pytest.mark.slow
def test_a_tiny_episode_tune_runs_resumes_an_interrupted_iteration_exactly_and_validates(tmp_path, capsys):
    (tmp_path / "dist.toml").write_text(tomli_w.dumps(DIST))
    f = tmp_path / "tune.toml"
    f.write_text(tomli_w.dumps(TINY_TUNE))
    spec = tune.load_tune(f)
    programs: dict = {}
    ref = tmp_path / "ref"
    tune.optimise(spec, ref, tune.episode_evaluator(spec, ref, programs), progress=False)
    calls = []

    def stop(n_chunk):  # the second iteration's first chunk is written, then the run dies
        calls.append(n_chunk)
        if len(calls) == 3:
            raise KeyboardInterrupt

    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        tune.optimise(spec, cut, tune.episode_evaluator(spec, cut, programs, after_chunk=stop), progress=False)
    assert _state(cut)["iteration"] == 1 and not (cut / "iterations" / "0001" / "episodes.parquet").exists()
    tune.optimise(spec, cut, tune.episode_evaluator(spec, cut, programs), resume=True, progress=False)
    assert _state(cut) == _state(ref)
    for i in ("0000", "0001"):
        a, b = (pd.read_parquet(d / "iterations" / i / "episodes.parquet") for d in (ref, cut))
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    a = pd.read_parquet(ref / "iterations" / "0000" / "episodes.parquet")
    assert sorted(a["point"].unique()) == [0, 1, 2] and len(a) == 6
    # common random numbers: every candidate met the same drawn objects and noise
    drawn = a.pivot(index="episode", columns="point", values="randomize.object.mass_kg")
    assert (drawn.nunique(axis=1) == 1).all()
    assert (a["controller.kp_pos"].nunique(), a["controller.grip_force_n"].nunique()) == (3, 3)
    seeds = [r["sweep_seed"] for r in _state(ref)["history"]]
    assert len(set(seeds)) == 2 and spec.distribution.seed not in seeds
    # the CLI finishes the same run: the learning curve, then the validation against the defaults
    assert main(["tune", str(f), "--out", str(ref), "--resume", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "defaults" in printed and "score gain" in printed
    doc = json.loads((ref / "report.json").read_text())
    assert doc["validation_seed"] == 1 and doc["defaults"]["values"]["controller.kp_pos"] == pytest.approx(0.8)
    assert (ref / "learning_curve.png").is_file() and (ref / "validation" / "episodes.parquet").is_file()
    assert (ref / "proposed.toml").is_file() == doc["tuned_wins"]


def test_an_iteration_keeps_only_the_programs_it_used():
    programs = {"a": 1, "b": 2}

    def run(cache):
        assert cache.get("a") == 1 and cache.get("c") is None
        cache["c"] = 3
        return "done"

    assert tune.keep_used(programs, run) == "done" and programs == {"a": 1, "c": 3}
    assert tune.keep_used(None, lambda cache: cache) is None
