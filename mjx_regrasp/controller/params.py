"""The controller's traced numbers as pytrees of arrays: gains, Algorithm 1 and objective
settings, the estimator's noise model.

The fields are those of the controller's config sections marked `traced=True`
(`config/schema.py`, the one source of truth). They enter the compiled episode program as
inputs, so a sweep vmaps a batch of them under one compile and a notebook changes them
without compiling again. A choice (e.g. explore.objective) enters as its index in the
field's `choices`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config.schema import ControllerConfig, EstimatorConfig, ExplorationConfig, GaitConfig, traced_fields


def section_type(name: str, section_cls: type) -> type:
    """A NamedTuple of the section's traced fields (arrays)."""
    cls = NamedTuple(name, [(f.name, jax.Array) for f in traced_fields(section_cls)])
    cls.__doc__ = f"Traced fields of {section_cls.__name__} as arrays (config/schema.py)."
    return cls


def section_values(section, params_type: type) -> NamedTuple:
    """One config section's traced values as arrays of `params_type` (choices as their index)."""
    values = {}
    for f in traced_fields(type(section)):
        v = getattr(section, f.name)
        choices = f.metadata.get("choices")
        values[f.name] = jnp.asarray(choices.index(v) if choices is not None else v)
    return params_type(**values)


ControllerParams = section_type("ControllerParams", ControllerConfig)
ExploreParams = section_type("ExploreParams", ExplorationConfig)
EstimatorParams = section_type("EstimatorParams", EstimatorConfig)
GaitParams = section_type("GaitParams", GaitConfig)


class ControlParams(NamedTuple):
    """Everything traced that the controller reads (the world's noise is not among it)."""

    controller: ControllerParams
    explore: ExploreParams
    estimator: EstimatorParams
    gait: GaitParams


def params_of(section) -> NamedTuple:
    """One of the controller's config sections as its params (traced values as arrays)."""
    types = {ControllerConfig: ControllerParams, ExplorationConfig: ExploreParams, EstimatorConfig: EstimatorParams,
             GaitConfig: GaitParams}
    return section_values(section, types[type(section)])
