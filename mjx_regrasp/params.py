"""Every traced number of an episode as one pytree of arrays, derived from the config.

The fields are those marked `traced=True` in `config.py` (the one source of truth): gains,
Algorithm 1 and objective settings, sensor noise. They enter the compiled episode program
as inputs, so a sweep vmaps a batch of them under one compile and a notebook changes them
without compiling again. A choice (e.g. explore.objective) enters as its index in the
field's `choices`.

    p = params.from_config(cfg)          # Params(controller=..., explore=..., noise=...)
    p.controller.kp_pos, p.explore.eta, p.noise.force_std_n
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import Config, ControllerConfig, EstimatorConfig, ExplorationConfig, NoiseConfig, sections, traced_fields


def _section_type(name: str, section_cls: type) -> type:
    fields = [(f.name, jax.Array) for f in traced_fields(section_cls)]
    cls = NamedTuple(name, fields)
    cls.__doc__ = f"Traced fields of {section_cls.__name__} as arrays (see config.py)."
    return cls


ControllerParams = _section_type("ControllerParams", ControllerConfig)
ExploreParams = _section_type("ExploreParams", ExplorationConfig)
NoiseParams = _section_type("NoiseParams", NoiseConfig)
EstimatorParams = _section_type("EstimatorParams", EstimatorConfig)


class Params(NamedTuple):
    controller: ControllerParams
    explore: ExploreParams
    noise: NoiseParams
    estimator: EstimatorParams


_TYPES = {"controller": ControllerParams, "explore": ExploreParams, "noise": NoiseParams,
          "estimator": EstimatorParams}


def section_from_config(section) -> NamedTuple:
    """One section's traced values as arrays (choices as their index)."""
    key = type(section)._key
    values = {}
    for f in traced_fields(type(section)):
        v = getattr(section, f.name)
        choices = f.metadata.get("choices")
        values[f.name] = jnp.asarray(choices.index(v) if choices is not None else v)
    return _TYPES[key](**values)


def from_config(cfg: Config) -> Params:
    return Params(**{k: section_from_config(getattr(cfg, k)) for k in _TYPES})


def stack(params: list[Params]) -> Params:
    """A leading axis over a list of Params (one row per point or episode)."""
    return jax.tree.map(lambda *a: jnp.stack(a), *params)


def broadcast(p: Params, n: int) -> Params:
    """The same Params for n episodes (leading axis n)."""
    return jax.tree.map(lambda a: jnp.broadcast_to(a, (n, *jnp.shape(a))), p)


def _check_complete() -> None:
    """Every section with traced fields has a params type here (import-time guard)."""
    with_traced = {k for k, c in sections().items() if traced_fields(c)}
    if with_traced != set(_TYPES):
        raise RuntimeError(f"params: traced sections {sorted(with_traced)} but types for {sorted(_TYPES)}")


_check_complete()
__all__ = ["ControllerParams", "ExploreParams", "NoiseParams", "EstimatorParams", "Params", "from_config",
           "section_from_config",
           "stack", "broadcast"]
