"""Sweep files (sweep_spec.py): parsing, clear errors, points, compile groups, chunk plans,
the shipped files, and the one override syntax."""

from pathlib import Path

import pytest
from presets import TINY_BASE, tiny_spec

from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import sweep_spec
from mjx_regrasp.study.cli import main

_spec = tiny_spec


def test_points_grid_and_random_are_deterministic():
    spec = sweep_spec.parse_sweep({"grid": [{"key": "controller.kp_pos", "values": [0.4, 0.8]},
                                       {"key": "noise.force_std_n", "values": [0.1, 0.2, 0.3]}],
                              "random": {"samples": 2, "axes": [{"key": "explore.eta", "low": 1e-5, "high": 1e-3,
                                                                 "log": True}]}})
    pts = sweep_spec.points(spec)
    assert len(pts) == 2 * 3 * 2
    assert pts == sweep_spec.points(spec)
    assert all(1e-5 <= p["explore.eta"] <= 1e-3 for p in pts)
    groups, chunks = sweep_spec.plan_chunks(spec, pts)
    assert len(groups) == 1  # gains, noise and eta are traced: one compile
    spec = sweep_spec.parse_sweep({"grid": [{"key": "explore.max_cycles", "values": [20, 40]},
                                       {"key": "object.mass_kg", "values": [0.03, 0.06]}]})
    groups, _ = sweep_spec.plan_chunks(spec, sweep_spec.points(spec))
    assert groups == [[0, 1], [2, 3]]  # N_max sets the schedule: one compile per value; mass is batched


def test_auto_chunk_size_follows_the_device_and_a_resumed_store_keeps_its_plan():
    auto = _spec(chunk_size="auto")
    assert sweep_spec.resolve_chunk_size(auto, {}, "gpu", 2) == 2 * sweep_spec.AUTO_CHUNK["gpu"]
    assert sweep_spec.resolve_chunk_size(auto, {}, "cpu", 1) == sweep_spec.AUTO_CHUNK["cpu"]
    assert sweep_spec.resolve_chunk_size(auto, {"chunk_size_resolved": 3}, "gpu", 1) == 3  # chunk files named by 3
    assert sweep_spec.resolve_chunk_size(_spec(chunk_size=5), {"chunk_size_resolved": 3}, "gpu", 1) == 5
    with pytest.raises(ConfigError, match="resolved first"):
        sweep_spec.plan_chunks(auto, sweep_spec.points(auto))
    _, chunks = sweep_spec.plan_chunks(auto, sweep_spec.points(auto), chunk_size=4)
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
    ({"grid": [{"keys": ["object.shape", "object.half_extents_m"], "values": [["egg"]]}]},
     r"every value must be a list of 2 \(one per key\)"),
    ({"grid": [{"keys": [], "values": [[1]]}]}, "keys must be a non-empty list"),
    ({"grid": [{"key": "object.shape", "keys": ["object.shape"], "values": ["egg"]}]}, "expected"),
    ({"grid": [{"keys": ["object.shape"], "values": [["egg"]]}, {"key": "object.shape", "values": ["egg"]}]},
     "an axis key appears twice"),
])
def test_bad_sweep_files_name_the_key(data, fragment):
    with pytest.raises(ConfigError, match=fragment):
        sweep_spec.parse_sweep(data)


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


def test_the_sweep_seed_seeds_every_episode_and_is_set_only_there():
    spec = _spec(seed=7)
    assert all(sweep_spec.point_config(spec, p).episode.seed == 7 for p in sweep_spec.points(spec))
    with pytest.raises(ConfigError, match="base.episode.seed"):
        _spec(base=TINY_BASE | {"episode": {"seed": 3}})
    with pytest.raises(ConfigError, match=r"grid\[0\]: episode.seed cannot be an axis"):
        _spec(grid=[{"key": "episode.seed", "values": [0, 1]}])


@pytest.mark.parametrize("name", ["smoke", "gains", "thresholds", "noise", "paper", "tracking", "gradient_estimators"])
def test_shipped_sweep_files_parse_and_validate(name):
    spec = sweep_spec.load_sweep(Path(__file__).resolve().parents[2] / "sweeps" / f"{name}.toml")
    pts = sweep_spec.points(spec)
    assert pts and all(sweep_spec.point_config(spec, p) for p in pts)
    if name == "paper":
        assert spec.episodes_per_point * len(pts) >= 1000


def test_one_override_syntax_config_keys_mean_the_base(tmp_path):
    """`mjx-regrasp sweep FILE --set sim.impl=warp` sets the base config, as --set does for
    every other command; sweep-file keys keep their names; `base.` still works."""
    f = tmp_path / "s.toml"
    f.write_text('episodes_per_point = 2\n[base]\ngait = { cycles = 1 }\n')
    spec = sweep_spec.load_sweep(f, ["sim.impl=warp", "episodes_per_point=5", "base.gait.cycles=3", "seed=4"])
    assert spec.base["sim"]["impl"] == "warp" and spec.base["gait"]["cycles"] == 3
    assert (spec.episodes_per_point, spec.seed) == (5, 4)
    with pytest.raises(ConfigError, match="unknown key sim.implementation"):
        sweep_spec.load_sweep(f, ["sim.implementation=warp"])
    with pytest.raises(ConfigError, match="unknown sweep key episodes"):
        sweep_spec.load_sweep(f, ["episodes=5"])


def test_zipped_axes_set_their_keys_together_and_shapes_get_their_own_compile():
    spec = sweep_spec.parse_sweep({"base": TINY_BASE, "episodes_per_point": 2, "chunk_size": 4, "grid": [
        {"keys": ["object.shape", "object.half_extents_m"],
         "values": [["sphere", [0.02, 0.02, 0.02]], ["sphere", [0.022, 0.022, 0.022]], ["egg", [0.02, 0.02, 0.027]],
                    ["egg", [0.021, 0.021, 0.028]]]},
        {"key": "controller.kp_pos", "values": [0.5, 0.8]}]})
    pts = sweep_spec.points(spec)
    assert len(pts) == 8 and pts[0] == {"object.shape": "sphere", "object.half_extents_m": [0.02, 0.02, 0.02],
                                        "controller.kp_pos": 0.5}
    groups, chunks = sweep_spec.plan_chunks(spec, pts)
    # spheres of two sizes share one compile (batched model fields); each egg mesh is its own
    assert [sorted({pts[i]["object.shape"] for i in g}) for g in groups] == [["sphere"], ["egg"], ["egg"]]
    assert sum(len(c.episodes) for c in chunks) == 16
    _, chunks = sweep_spec.plan_chunks(spec, pts, skip={0, 1})
    assert 0 not in {p for c in chunks for p, _ in c.episodes}
    assert sweep_spec.parse_sweep(spec.as_dict()).grid == spec.grid  # the manifest's form reads back
