"""Traced parameters (params.py): derived from config.py's traced fields, and really read
from the params pytree in the hot path, never from the config an Episode was built with."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import ConfigError, config_from_dict, sections, to_dict, traced_fields, traced_keys
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


def test_params_types_are_the_traced_fields_in_order():
    p = params_mod.from_config(config_from_dict({}))
    with_traced = {name: cls for name, cls in sections().items() if traced_fields(cls)}
    assert set(with_traced) == set(params_mod.Params._fields) == {"controller", "explore", "noise", "estimator", "gait",
                                                                   "episode"}
    for name, cls in with_traced.items():
        assert type(getattr(p, name))._fields == tuple(f.name for f in traced_fields(cls))


def test_a_choice_enters_as_its_index():
    cfg = config_from_dict({"explore": {"objective": "superposition"}})
    assert int(params_mod.from_config(cfg).explore.objective) == 1


def _other_traced_values():
    """A valid config in which every traced field differs from the default."""
    d = to_dict(config_from_dict({"gait": {"preset": "paper"}}))  # the scene fixture's gait (static)
    for key in traced_keys():
        section, name = key.split(".")
        field = next(f for f in dataclasses.fields(sections()[section]) if f.name == name)
        v = d[section][name]
        choices = field.metadata.get("choices")
        if choices:
            candidates = [c for c in choices if c != v]
        elif isinstance(v, int) and not isinstance(v, bool):
            candidates = [v - 3, v + 3]
        else:
            candidates = [v * 0.8, v * 1.1, 1e-3] if v else [1e-3]
        for c in candidates:
            try:
                config_from_dict({section: {name: c}})
            except ConfigError:
                continue
            d[section][name] = c
            break
        else:
            raise AssertionError(f"no valid other value for {key}")
    return config_from_dict(d)


STEP_TOL = 0.0  # the same program on the same inputs: bit-identical


def test_no_traced_value_is_read_from_the_config(scene):
    """The same episode code built with the default config and with a config whose every
    traced field differs, both fed that second config's params: one control cycle in every
    phase must agree exactly. A traced field read from the Episode's config (a constant
    baked into the program) would make them differ, and then program reuse and group
    batching would silently use the wrong value."""
    other = _other_traced_values()
    p = params_mod.from_config(other)
    d0 = scene_mod.reset(scene)
    s_default, s_other = Episode(scene, scene.cfg), Episode(scene, other)
    sch = s_default.schedule
    start = sch.fixed + sch.settle
    times = [0, sch.fixed, start + 1, start + sch.relax + 1, start + sch.relax + sch.move + 1]

    def control(ep):
        fn = jax.jit(lambda d, t: (lambda dec, z: (z, dec.info))(*ep.control(ep.init(d, 0, p)._replace(t=t), p)))
        return [fn(d0, jnp.asarray(t)) for t in times]

    for (z_a, info_a), (z_b, info_b) in zip(control(s_default), control(s_other)):
        np.testing.assert_allclose(np.asarray(z_a), np.asarray(z_b), atol=STEP_TOL)
        for a, b in zip(jax.tree.leaves(info_a), jax.tree.leaves(info_b)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=STEP_TOL)


def test_stack_and_broadcast_add_a_leading_axis():
    p = params_mod.from_config(config_from_dict({}))
    assert params_mod.broadcast(p, 3).controller.kp_pos.shape == (3,)
    s = params_mod.stack([p, p._replace(controller=p.controller._replace(kp_pos=jnp.asarray(0.4)))])
    assert s.controller.kp_pos.tolist() == pytest.approx([0.8, 0.4])
