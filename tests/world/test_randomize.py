"""Domain randomisation (randomize.py, a sweep file's [randomize]): per-episode draws from the
episode key, the same model edits on MJX and C MuJoCo, a sweep whose drawn friction really
reaches the physics (a slippery object drops) on both backends, and drawn sizes (each
episode its own object and grasp)."""

import json

import numpy as np
import pandas as pd
import pytest
from mujoco import mjx
from presets import TINY_BASE
from scipy import stats

from mjx_regrasp.config import ConfigError, load_config, merge_overrides
from mjx_regrasp.study import sweep
from mjx_regrasp.study.sweep_spec import parse_sweep
from mjx_regrasp.world import randomize, scene
from mjx_regrasp.world.grasp_synthesis import GraspError

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

AXES = randomize.parse({"object.friction": {"low": 0.6, "high": 1.4},
                        "object.mass_kg": {"low": 0.03, "high": 0.12, "log": True}})


def test_draws_come_from_the_episode_key_alone():
    a = randomize.numeric(randomize.draw(AXES, 5, np.arange(6)))
    b = randomize.numeric(randomize.draw(AXES, 5, [3, 4, 5]))
    np.testing.assert_array_equal(a[3:], b)  # not the batch or chunk
    assert not np.allclose(a, randomize.numeric(randomize.draw(AXES, 6, np.arange(6))))  # the seed
    assert ((a[:, 0] >= 0.6) & (a[:, 0] <= 1.4)).all() and ((a[:, 1] >= 0.03) & (a[:, 1] <= 0.12)).all()
    many = randomize.numeric(randomize.draw(AXES, 0, np.arange(2000)))
    # log-uniform: log(mass) uniform, so its median is the geometric mean (2000 draws: 3 % tolerance)
    assert np.median(many[:, 1]) == pytest.approx(np.sqrt(0.03 * 0.12), rel=0.03)
    assert np.median(many[:, 0]) == pytest.approx(1.0, rel=0.03)


@pytest.mark.parametrize("table, fragment", [
    ({"object.radius_m": {"low": 0.01, "high": 0.02}}, "cannot be drawn per episode"),
    ({"object.friction": {"low": 1.0, "high": 0.5}}, "low < high"),
    ({"object.friction": {"low": 0.01, "high": 0.5}}, "object.friction: expected >= 0.05"),
    ({"object.mass_kg": {"low": 0.0, "high": 0.1, "log": True}}, "log sampling needs low > 0"),
    ({"object.friction": [0.5, 1.0]}, r"expected \{low = ..., high = ...\} or \{choices"),
    ({"object.shape": {"low": 0, "high": 1}}, r"expected \{choices"),
    ({"object.shape": {"choices": ["sphere", "cube"]}}, "distinct choices from"),
    ({"gait.cycles": {"low": 1, "high": 6}}, "integer = true"),
    ({"gait.rotation_step_rad": {"low": 0.01, "high": 0.6, "signed": True}},
     "gait.rotation_step_rad: expected >= -0.5"),
    ({"sim.timestep_s": {"low": 0.001, "high": 0.002}}, "cannot be drawn per episode"),
    ({"object.aspect": {"low": 1.0, "high": 1.5}}, "need object.extent_m"),
    ({"object.scale": {"low": 0.9, "high": 1.1}, "object.extent_m": {"low": 0.03, "high": 0.05}}, "not both"),
])
def test_bad_randomize_tables_name_the_key(table, fragment):
    with pytest.raises(ConfigError, match=fragment):
        randomize.parse(table)


def test_mjx_and_c_mujoco_get_the_same_edits():
    sc = scene.make_scene(load_config(overrides=["sim.impl=mujoco"]))
    m = sc.mj_model
    geom, body = m.geom(scene.OBJECT_GEOM).id, m.body(scene.OBJECT_BODY).id
    values = np.array([0.7, 0.09])
    edited = randomize.apply_mj(m, AXES, values, geom, body)
    assert m.geom_friction[geom, 0] == pytest.approx(1.0)  # the original is untouched
    assert edited.geom_friction[geom, 0] == pytest.approx(0.7) and edited.body_mass[body] == pytest.approx(0.09)
    np.testing.assert_allclose(edited.body_inertia[body], m.body_inertia[body] * 0.09 / m.body_mass[body])
    via_mjx = randomize.apply_mjx(mjx.put_model(m), AXES, values, geom, body)
    ref = mjx.put_model(edited)
    for field in ("geom_friction", "body_mass", "body_inertia"):
        np.testing.assert_allclose(np.asarray(getattr(via_mjx, field)), np.asarray(getattr(ref, field)), rtol=1e-6)


def test_a_drawn_slippery_object_drops_and_the_draws_are_stored(tmp_path):
    """On C MuJoCo, each episode's edited MjModel; MJX's edit of the same fields is checked
    against it above (test_mjx_and_c_mujoco_get_the_same_edits), and MJX's episodes with
    per-episode model fields against C MuJoCo in tests/backends/test_sweep_backends.py."""
    impl = "mujoco"
    base = merge_overrides(TINY_BASE, [f"sim.impl='{impl}'"])
    spec = parse_sweep({"name": "r", "base": base, "episodes_per_point": 2, "seed": 0, "chunk_size": 2,
                        "grid": [{"key": "controller.kp_pos", "values": [0.5]}],
                        "randomize": {"object.friction": {"low": 0.05, "high": 0.06},
                                      "object.mass_kg": {"low": 0.04, "high": 0.06}}})
    out = sweep.run_sweep(spec, tmp_path / impl, progress=False)
    e = pd.read_parquet(out / "episodes.parquet")
    np.testing.assert_allclose(e[["randomize.object.friction", "randomize.object.mass_kg"]].to_numpy(),
                               randomize.numeric(randomize.draw(spec.randomize, 0, [0, 1])))
    assert e["dropped"].all()  # at mu = 0.05 nothing holds the sphere (the nominal mu = 1 holds it)
    binned = pd.read_csv(out / "summary_randomized.csv")
    assert set(binned["randomized"]) == {"object.friction", "object.mass_kg"} and binned["n"].sum() == 4


def test_warp_refuses_randomize(tmp_path):
    spec = parse_sweep({"name": "r", "base": merge_overrides(TINY_BASE, ["sim.impl='warp'"]), "episodes_per_point": 1,
                        "randomize": {"object.friction": {"low": 0.5, "high": 0.6}}})
    with pytest.raises(ConfigError, match="needs sim.impl 'jax' or 'mujoco'"):
        sweep.run_sweep(spec, tmp_path / "w", progress=False)
    assert not (tmp_path / "w").exists()


NO_GRASP_ABOVE_M = 0.0251  # the test's stand-in for grasp synthesis failing (a real miss takes 8-15 s)


def test_a_drawn_size_gives_each_episode_its_own_object_and_grasp(tmp_path, monkeypatch):
    """object.scale: every episode's half extents times its drawn factor, each with its own
    grasp (C MuJoCo: each episode's own MjModel; MJX-JAX stacks the same variants, the
    batched-model program of tests/test_sweep_backends.py); an episode whose drawn size has
    no grasp is a counted no-grasp row with its draws, and the others run. Seed 0 draws
    1.0064, 0.9880, 0.9954 (x 5 cm); grasp synthesis is made to fail above 5.02 cm."""
    real = scene.grasp_for

    def grasp_for(cfg, path=None):
        if cfg.object.half_extents_m[0] > NO_GRASP_ABOVE_M:
            raise GraspError(f"no grasp above {NO_GRASP_ABOVE_M} m (test)")
        return real(cfg, path)

    monkeypatch.setattr(scene, "grasp_for", grasp_for)
    base = merge_overrides(TINY_BASE, ["sim.impl='mujoco'"])
    spec = parse_sweep({"name": "s", "base": base, "episodes_per_point": 3, "seed": 0, "chunk_size": 2,
                        "grid": [{"key": "controller.kp_pos", "values": [0.8]}],
                        "randomize": {"object.scale": {"low": 0.98, "high": 1.04}}})
    out = sweep.run_sweep(spec, tmp_path / "s", progress=False)
    e = pd.read_parquet(out / "episodes.parquet")
    scale = randomize.numeric(randomize.draw(spec.randomize, 0, [0, 1, 2]))[:, 0]
    np.testing.assert_allclose(e["randomize.object.scale"], scale)
    np.testing.assert_allclose(e["object_extent_m"], 0.05 * scale)
    assert list(e["no_grasp"]) == [True, False, False]
    assert not e["dropped"].any() and (e.loc[1:, "rotation_achieved_rad"] > 0.08).all()
    assert e.loc[1, "force_error_rms_n"] != e.loc[2, "force_error_rms_n"]  # two objects, two episodes
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["no_grasp_episodes"] == {"0:0": f"no grasp above {NO_GRASP_ABOVE_M} m (test)"}
    binned = pd.read_csv(out / "summary_randomized.csv")
    assert set(binned["randomized"]) == {"object.scale"} and binned["n"].sum() == 3
    summary = pd.read_csv(out / "summary.csv")  # the drawn sizes are summarised, not one episode's label
    assert "object_extent_m" not in summary and summary.loc[0, "object_extent_m_mean"] == pytest.approx(
        e.loc[1:, "object_extent_m"].mean())


@pytest.mark.parametrize("table, fragment", [
    ({"object.scale": {"low": 0.0, "high": 1.1}}, "factor low > 0"),
    ({"object.scale": {"low": 2.1, "high": 2.5}}, r"object.half_extents_m"),
])
def test_bad_size_draws_name_the_key(tmp_path, table, fragment):
    spec_of = lambda shape: parse_sweep({  # noqa: E731
        "name": "s", "base": merge_overrides(TINY_BASE, ["sim.impl='mujoco'", f"object.shape='{shape}'"]),
        "episodes_per_point": 1, "randomize": table})
    with pytest.raises(ConfigError, match=fragment):
        sweep.run_sweep(spec_of("sphere"), tmp_path / "s", progress=False)
    assert not (tmp_path / "s").exists()


def test_geometry_gives_the_drawn_extent_and_aspect():
    """randomize.geometry: the largest extent across is the drawn one, the largest over the
    smallest extent the drawn aspect (a capsule at least CAPSULE_MIN_ASPECT), an ellipsoid's long
    semi-axis on the drawn axis."""
    for shape in ("sphere", "ellipsoid", "capsule", "cylinder", "egg"):
        for long_axis in randomize.AXES_XYZ:
            h = randomize.geometry(shape, 0.05, 1.4, long_axis)
            assert 2 * max(h) == pytest.approx(0.05)
            want = 1.0 if shape == "sphere" else 1.4
            assert max(h) / min(h) == pytest.approx(want)
            if shape == "ellipsoid":
                assert int(np.argmax(h)) == randomize.AXES_XYZ.index(long_axis)
    h = randomize.geometry("capsule", 0.05, 1.0)
    assert h[2] / h[0] == pytest.approx(randomize.CAPSULE_MIN_ASPECT)


def test_drawn_config_values_make_each_episode_its_own_config():
    """Choices, integers and signed values: drawn from the episode key alone, both signs of a
    signed value equally likely and mirrored, each episode's config carrying them."""
    axes = randomize.parse({"object.shape": {"choices": ["sphere", "egg"]},
                            "object.extent_m": {"low": 0.03, "high": 0.07},
                            "gait.rotation_step_rad": {"low": 0.035, "high": 0.175, "signed": True},
                            "gait.cycles": {"low": 1, "high": 6, "integer": True}})
    many = randomize.draw(axes, 3, np.arange(4000))
    assert set(many[:, 0]) == {"sphere", "egg"} and set(many[:, 3]) == set(range(1, 7))
    step = many[:, 2].astype(float)
    assert (np.abs(step) >= 0.035).all() and (np.abs(step) <= 0.175).all()
    assert (step < 0).mean() == pytest.approx(0.5, abs=0.03)
    # the two signs' magnitudes come from one distribution (two-sample Kolmogorov-Smirnov)
    assert stats.ks_2samp(step[step > 0], -step[step < 0]).pvalue > 1e-3
    np.testing.assert_array_equal(randomize.draw(axes, 3, [7, 8])[:, 2], many[7:9, 2])
    base = load_config()
    for row in many[:20]:
        cfg = randomize.episode_config(base, axes, row, "test")
        assert cfg.object.shape == row[0] and cfg.gait.cycles == row[3]
        assert cfg.gait.rotation_step_rad == row[2] and 2 * max(cfg.object.half_extents_m) == pytest.approx(row[1])
    assert randomize.parse({k: randomize.as_dict(a) for k, a in zip(
        ["object.shape", "object.extent_m", "gait.rotation_step_rad", "gait.cycles"], axes)}) == axes
