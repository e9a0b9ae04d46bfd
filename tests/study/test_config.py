import importlib.util
import math

import pytest

from mjx_regrasp.config import (
    Config,
    ConfigError,
    config_from_dict,
    load_config,
    parse_override,
    to_dict,
)


def test_defaults_are_the_papers():
    cfg = load_config()
    assert cfg.object.shape == "sphere" and cfg.object.radius_m == pytest.approx(0.025)  # 5 cm sphere
    assert cfg.object.half_extents_m == (0.025, 0.025, 0.025)
    assert cfg.grasp.object_pos_palm_m == () and cfg.grasp.azimuth_rad == ()  # synthesised
    assert cfg.noise.contact_pos_std_m == pytest.approx(0.003)  # 0.3 cm
    assert cfg.noise.force_std_n == pytest.approx(0.1)
    assert cfg.noise.object_pos_std_m == 0.0
    assert cfg.sim.impl == "auto"  # resolved where a run starts, not on load


def test_loading_a_config_starts_no_jax():
    """Loading, validating and overriding a config is pure Python: JAX is not even imported."""
    import subprocess
    import sys

    code = ("import sys; from mjx_regrasp.config import load_config; "
            "load_config(overrides=['noise.force_std_n=0.2']); print('jax' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False", res.stdout + res.stderr


def test_auto_impl_is_the_fastest_backend_present(monkeypatch):
    """auto resolves where a run starts (manifests name the backend that ran); a GPU gets warp
    where warp-lang is installed, jax without it; a sweep that draws model fields gets jax there."""
    import jax

    from mjx_regrasp.study import sweep_spec
    from mjx_regrasp.world.scene import fastest_impl, resolve_impl

    assert jax.default_backend() == "cpu" and fastest_impl() == "mujoco"
    assert resolve_impl(load_config(overrides=["sim.impl=auto"])).sim.impl == "mujoco"
    assert resolve_impl(load_config(overrides=["sim.impl=jax"])).sim.impl == "jax"  # an explicit choice stays
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert fastest_impl() == ("warp" if importlib.util.find_spec("warp") else "jax")
    monkeypatch.setattr(sweep_spec, "fastest_impl", lambda: "warp")
    rnd = {"object.friction": {"low": 0.5, "high": 1.0}}
    assert sweep_spec.parse_sweep({"randomize": rnd}).base["sim"]["impl"] == "jax"
    assert "sim" not in sweep_spec.parse_sweep({}).base  # nothing drawn: auto stays auto
    explicit = sweep_spec.parse_sweep({"randomize": rnd, "base": {"sim": {"impl": "warp"}}})
    assert explicit.base["sim"]["impl"] == "warp"  # the user's choice, refused later with a clear error


def test_toml_file_and_dotted_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('[object]\nhalf_extents_m = [0.03, 0.03, 0.03]\n[sim]\nimpl = "warp"\n')
    cfg = load_config(f, ["object.mass_kg=0.1", "noise.force_std_n=0.2", "sim.impl=jax"])
    assert cfg.object.radius_m == pytest.approx(0.03)
    assert cfg.object.mass_kg == pytest.approx(0.1)
    assert cfg.noise.force_std_n == pytest.approx(0.2)
    assert cfg.sim.impl == "jax"  # an override beats the file; a bare word is a string


def test_round_trip_through_dict():
    cfg = load_config(overrides=["grasp.azimuth_rad=[3.0, 0.5, 0.0, -0.5]"])
    again = config_from_dict(to_dict(cfg))
    assert again == cfg
    assert isinstance(again.grasp.azimuth_rad, tuple)


def test_ints_are_accepted_for_floats():
    assert load_config(overrides=["object.friction=1"]).object.friction == 1.0


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("object.radius_m=0.02", "unknown key object.radius_m"),
        ("objekt.shape='egg'", "unknown key objekt"),
        ("object.half_extents_m=[0.5, 0.02, 0.02]", "object.half_extents_m[0]: expected <= 0.05"),
        ("object.half_extents_m=['big', 0.02, 0.02]", "object.half_extents_m[0]: expected a number"),
        ("object.half_extents_m=[0.02, 0.02]", "object.half_extents_m: expected a list of 3 values"),
        ("object.shape='cube'", "object.shape: expected one of ['sphere', 'ellipsoid'"),
        ("object.shape='capsule'\nobject.half_extents_m=[0.02, 0.02, 0.01]", "half length (third, 0.01)"),
        ("object.shape='capsule'\nobject.half_extents_m=[0.02, 0.02, 0.02]", "must be more than its radius"),
        ("grasp.object_pos_palm_m=[0.01, 0.02]", "grasp.object_pos_palm_m: expected [] or 3 values"),
        ("grasp.object_quat_palm=[0, 0, 0, 0]", "grasp.object_quat_palm: expected [] or a non-zero quaternion"),
        ("gait.order=[]", "gait.order: expected at least one finger"),
        ("noise.force_std_n=-0.1", "noise.force_std_n: expected >= 0.0"),
        ("noise.contact_pos_std_m=nan", "noise.contact_pos_std_m: expected a finite number"),
        ("sim.impl='cuda'", "sim.impl: expected one of ['auto', 'jax', 'warp', 'mujoco']"),
        ("sim.substeps=2.5", "sim.substeps: expected an integer"),
        ("hold.batch=0", "hold.batch: expected >= 1"),
        ("grasp.azimuth_rad=[1.0, 2.0]", "grasp.azimuth_rad: expected [] or 4 values"),
        ("object=3", "object: expected a table"),
    ],
)
def test_bad_values_name_the_key(override, fragment):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=override.split("\n"))
    assert fragment in str(e.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[object\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(bad)


def test_override_syntax():
    assert parse_override("a.b=1") == (["a", "b"], 1)
    assert parse_override("a=[1, 2]") == (["a"], [1, 2])
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_override("a.b")
    with pytest.raises(ConfigError, match="empty key"):
        parse_override("a..b=1")


def test_configs_are_frozen():
    cfg = Config()
    with pytest.raises(AttributeError):
        cfg.object.shape = "egg"  # type: ignore[misc]
    assert math.isclose(cfg.sim.control_dt_s, 0.01)


def test_traced_fields_are_marked_in_the_config():
    """The one source of truth for what a sweep batches under one compile."""
    from mjx_regrasp.config import is_traced, traced_keys

    keys = set(traced_keys())
    assert {"controller.kp_pos", "noise.force_std_n", "explore.eta", "explore.objective", "episode.seed"} <= keys
    for static in ("explore.max_cycles", "explore.estimator", "explore.filter", "gait.cycles", "sim.impl",
                   "object.half_extents_m", "object.shape", "episode.log_every"):
        assert not is_traced(static), static
    assert all(is_traced(k) for k in keys) and not is_traced("nosuch.key")
