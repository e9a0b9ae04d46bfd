"""The one protocol every physics backend implements: a compiled batch of episodes of one
static config, run on a fixed number of episodes at a time."""

from __future__ import annotations

from typing import Protocol

import jax
import numpy as np

from mjx_regrasp.config import Config
from mjx_regrasp.world.episode import Episode, LogRow
from mjx_regrasp.world.params import Params
from mjx_regrasp.world.scoring import Score


class Backend(Protocol):
    """A batch program for model variants of one static config (`cfg`, the first variant's).

    `run(episodes (P,), params (P, ...), variants (P,), draws (P, R) or None)` runs P
    episodes: their indices (which fold their keys), their traced numbers, the model variant
    each one uses and, with `randomized` axes, each one's drawn object values. It returns
    (their scores, their logs or None). P is `padded` (MJX: the compiled shape), or any number
    where `padded` is None (C MuJoCo: its controller runs in fixed blocks)."""

    cfg: Config
    episode: Episode
    padded: int | None
    with_log: bool
    randomized: tuple  # world.randomize.Axis: per-episode model values

    def run(self, episodes: jax.Array, params: Params, variants: list[int],
            draws: np.ndarray | None) -> tuple[Score, LogRow | None]: ...
