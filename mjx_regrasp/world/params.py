"""Every traced number of an episode as one pytree of arrays: the controller's
(`controller.params`) and the sensors' noise, derived from the config's traced fields.

    p = params.from_config(cfg)          # Params(controller=..., explore=..., noise=..., estimator=..., gait=...,
                                         #        episode=...)
    p.controller.kp_pos, p.explore.eta, p.noise.force_std_n
    p.control                            # what the controller sees: ControlParams
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config import Config, EpisodeConfig, NoiseConfig, sections, traced_fields
from mjx_regrasp.controller.params import (
    ControllerParams,
    ControlParams,
    EstimatorParams,
    ExploreParams,
    GaitParams,
    section_type,
    section_values,
)

NoiseParams = section_type("NoiseParams", NoiseConfig)
EpisodeParams = section_type("EpisodeParams", EpisodeConfig)  # the seed: the world's, never the controller's


class Params(NamedTuple):
    controller: ControllerParams
    explore: ExploreParams
    noise: NoiseParams
    estimator: EstimatorParams
    gait: GaitParams
    episode: EpisodeParams

    @property
    def control(self) -> ControlParams:
        """What the controller is told: its own sections, the vision latency its filter assumes
        resolved (estimator.vision_latency_cycles, or where that is -1 the sensors' actual
        one, as a robot with a calibrated vision pipeline knows it)."""
        assumed = self.estimator.vision_latency_cycles
        estimator = self.estimator._replace(
            vision_latency_cycles=jnp.where(assumed < 0, self.noise.vision_latency_cycles, assumed))
        return ControlParams(controller=self.controller, explore=self.explore, estimator=estimator, gait=self.gait)


_TYPES = {"controller": ControllerParams, "explore": ExploreParams, "noise": NoiseParams,
          "estimator": EstimatorParams, "gait": GaitParams, "episode": EpisodeParams}


def section_from_config(section) -> NamedTuple:
    """One section's traced values as arrays (choices as their index)."""
    return section_values(section, _TYPES[type(section)._key])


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
