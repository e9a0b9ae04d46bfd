"""Batched model variants of one scene: the object and grasp values of a sweep's points
(radius, mass, friction, start pose) as stacked mjx.Model leaves, vmapped with the episodes.

Each variant is compiled by MuJoCo on the host (mass, size and inertia change derived fields
too), and only the leaves that differ are stacked; all other leaves are shared.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.world.scene import ModelError, Scene

if TYPE_CHECKING:
    from mujoco import mjx

# leaves of mjx.Model's static part that may differ between our compiled variants without
# changing any computation: the hfield bounding radii (the scene has no height fields)
_HFIELD_STATIC = "geom_rbound_hfield"


@dataclasses.dataclass(frozen=True, eq=False)
class ModelStack:
    """Several compiled variants of one scene (object radius, mass, friction, start pose...)
    as a template mjx.Model plus the leaves that differ, stacked on a leading point axis.
    `select(points)` gathers per-episode leaves; `build(leaves)` (traceable, under vmap)
    puts one episode's leaves into the template. Same structure is checked, not assumed."""

    template: mjx.Model
    treedef: Any
    varying: tuple[int, ...]  # indices of differing leaves in tree_flatten(template)
    values: tuple[jax.Array, ...]  # per varying leaf: (P, ...) over the points
    qpos0: jax.Array  # (P, nq)
    ctrl0: jax.Array  # (P, 14)

    def select(self, points) -> tuple[tuple[jax.Array, ...], jax.Array, jax.Array]:
        idx = jnp.asarray(points)
        return tuple(v[idx] for v in self.values), self.qpos0[idx], self.ctrl0[idx]

    def build(self, leaves: tuple[jax.Array, ...]) -> mjx.Model:
        flat = list(jax.tree_util.tree_flatten(self.template)[0])
        for i, leaf in zip(self.varying, leaves):
            flat[i] = leaf
        return jax.tree_util.tree_unflatten(self.treedef, flat)


def stack_models(scenes: list[Scene]) -> ModelStack:
    """Stack the models of scenes compiled from one file with different numeric fields.

    Raises ModelError if they differ in structure (sizes, static fields, impl): such
    variants cannot share one compiled program."""
    if not scenes:
        raise ValueError("stack_models: no scenes")
    base = scenes[0]
    if base.cfg.sim.impl != "jax":
        raise ModelError(f"batched model fields need sim.impl='jax', got {base.cfg.sim.impl!r}")
    models = []
    for sc in scenes:
        model = sc.model
        impl = getattr(model, "_impl", None)
        if impl is not None and hasattr(impl, _HFIELD_STATIC) and sc.mj_model.nhfield == 0:
            model = model.replace(_impl=impl.replace(**{_HFIELD_STATIC: getattr(base.model._impl, _HFIELD_STATIC)}))
        models.append(model)
    leaves0, treedef = jax.tree_util.tree_flatten(models[0])
    flats = []
    for sc, model in zip(scenes, models):
        leaves, td = jax.tree_util.tree_flatten(model)
        if td != treedef or any(np.shape(a) != np.shape(b) for a, b in zip(leaves, leaves0)):
            raise ModelError(f"model variant {sc.cfg.object} / {sc.cfg.grasp} differs in structure from the first; "
                             "it cannot be batched with it")
        flats.append(leaves)
    varying = tuple(i for i, leaf in enumerate(leaves0)
                    if any(not np.array_equal(np.asarray(f[i]), np.asarray(leaf)) for f in flats[1:]))
    values = tuple(jnp.stack([jnp.asarray(f[i]) for f in flats]) for i in varying)
    return ModelStack(template=models[0], treedef=treedef, varying=varying, values=values,
                      qpos0=jnp.asarray(np.stack([sc.qpos0 for sc in scenes])),
                      ctrl0=jnp.asarray(np.stack([sc.ctrl0 for sc in scenes])))


