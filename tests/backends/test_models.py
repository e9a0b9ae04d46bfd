"""Batched model variants (models.py): stacked leaves, per-variant initial grasps."""

import dataclasses

import numpy as np
import pytest
from mujoco import mjx

from mjx_regrasp.backends import models
from mjx_regrasp.config import load_config
from mjx_regrasp.world import scene as scene_mod

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


def test_model_stack_batches_only_the_differing_fields(scene):
    """Stacked variants: each built model carries its own object fields, the rest is the
    template; each episode's initial data equals that variant's own reset."""
    other = scene_mod.make_scene(load_config(overrides=["sim.impl=jax", "object.half_extents_m=[0.026, 0.026, 0.026]",
                                                        "object.mass_kg=0.1", "object.friction=0.8"]))
    stack = models.stack_models([scene, other])
    geom = scene.mj_model.geom(scene_mod.OBJECT_GEOM).id
    body = scene.mj_model.body(scene_mod.OBJECT_BODY).id
    leaves, qpos0, ctrl0 = stack.select([1, 0])
    # initial_data's two stages, forward through the jitted one that reset compiles anyway
    start = lambda m, q, c: scene_mod.forward(m, scene_mod.welded_grasp(scene, q, c))  # noqa: E731
    for lane, sc in enumerate([other, scene]):
        model = stack.build(tuple(v[lane] for v in leaves))
        assert float(model.geom_size[geom, 0]) == pytest.approx(sc.mj_model.geom_size[geom, 0])
        assert float(model.geom_friction[geom, 0]) == pytest.approx(sc.mj_model.geom_friction[geom, 0])
        assert float(model.body_mass[body]) == pytest.approx(sc.mj_model.body_mass[body])
        np.testing.assert_allclose(np.asarray(model.dof_damping), sc.mj_model.dof_damping)  # shared leaf
        d = start(model, qpos0[lane], ctrl0[lane])
        np.testing.assert_allclose(np.asarray(d.xpos), np.asarray(scene_mod.reset(sc).xpos), atol=1e-6)
    assert len(stack.varying) < 20  # object fields and what MuJoCo derives from them, not the hand


def test_models_of_different_structure_are_not_stacked(scene):
    hand_only = dataclasses.replace(scene, model=mjx.put_model(scene_mod.build_hand_model()))
    with pytest.raises(scene_mod.ModelError, match="differs in structure"):
        models.stack_models([scene, hand_only])
