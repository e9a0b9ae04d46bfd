"""Domain randomisation within one sweep point: the object's friction and mass drawn per
episode from the episode's own key, applied as model fields of that episode (MJX: the
batched mjx.Model leaves under vmap; C MuJoCo: an edited copy of the MjModel per episode).

Sweep file:
    [randomize]
    "object.friction" = { low = 0.6, high = 1.4 }
    "object.mass_kg" = { low = 0.03, high = 0.12, log = true }

A draw is u ~ U(0, 1) from fold_in(fold_in(fold_in(PRNGKey(seed), episode), SALT), axis), so
it depends on the sweep's seed, the episode index and the axis alone (not on the batch or
chunk size), and the values are low + u (high - low), or log-uniform. They are stored with
each episode's row (`randomize.<key>`); `sweep.finalize` bins success against them.

Mass: body_mass and body_inertia (scaled by the mass ratio: the same shape, the same density
profile). MuJoCo's compile-time body_invweight0 / dof_invweight0, which only scale the
constraint regularisation, stay those of the nominal mass.

Size: "object.scale" = { low = 0.9, high = 1.1 } multiplies every half extent of the point's
object by the drawn factor (the shape's proportions kept, the mass as configured or drawn).
A new size needs its own grasp, so each episode becomes its own model variant: the sweep
synthesises a grasp per drawn size on the host before it runs (grasp_synthesis, 0.1-7 s
each on a 2-core CPU), stacks the variants' model fields (MJX-JAX: one compiled program for
all sizes) or steps each episode's own MjModel (C MuJoCo); an episode whose size has no
grasp is a counted no-grasp row with its drawn values. The egg's mesh is compiled into the
program, so its size is swept as a grid axis instead.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_regrasp.config import Config, ConfigError, config_from_dict, to_dict

SCALE = "object.scale"  # a factor on the object's half extents (not a config key)
MODEL_KEYS = ("object.friction", "object.mass_kg")  # edits of one model's fields (apply_mj/apply_mjx)
KEYS = (*MODEL_KEYS, SCALE)
SALT = 2**30 + 17  # far from the cycle indices the episode folds into its own key


@dataclasses.dataclass(frozen=True)
class Axis:
    """A drawn value's key and range (uniform, or log-uniform with `log`)."""

    key: str
    low: float
    high: float
    log: bool = False


def parse(table) -> tuple[Axis, ...]:
    """The sweep file's [randomize] table, validated (keys, ranges inside the config's bounds)."""
    if not isinstance(table, dict):
        raise ConfigError("randomize: expected a table of key = {low, high, log}")
    axes = []
    for key, spec in table.items():
        if key not in KEYS:
            raise ConfigError(f"randomize: {key!r} cannot be drawn per episode; choose from {list(KEYS)}")
        if not isinstance(spec, dict) or set(spec) - {"low", "high", "log"} or not {"low", "high"} <= set(spec):
            raise ConfigError(f"randomize.{key}: expected {{low = ..., high = ..., log = false}}")
        lo, hi, log = spec["low"], spec["high"], spec.get("log", False)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
            raise ConfigError(f"randomize.{key}: expected numbers low < high, got {lo!r}, {hi!r}")
        if not isinstance(log, bool) or (log and lo <= 0):
            raise ConfigError(f"randomize.{key}: log must be true or false, and log sampling needs low > 0")
        if key == SCALE:  # each point's scaled sizes are checked against the config (scaled_config)
            if lo <= 0:
                raise ConfigError(f"randomize.{key}: expected a factor low > 0, got {lo!r}")
        else:
            section, name = key.split(".")
            for v in (lo, hi):  # the config's own range check, with its message
                try:
                    config_from_dict({section: {name: float(v)}})
                except ConfigError as e:
                    raise ConfigError(f"randomize.{key}: {e}") from None
        axes.append(Axis(key, float(lo), float(hi), log))
    return tuple(axes)


def draw(axes: tuple[Axis, ...], seed: int, episodes) -> np.ndarray:
    """(n, len(axes)) values for the episodes, from their keys (see the module docstring)."""
    episodes = np.asarray(episodes, np.int64)
    if not axes:
        return np.zeros((len(episodes), 0))
    u = np.asarray(_uniforms(seed, jnp.asarray(episodes), len(axes)), np.float64)
    lo = np.array([a.low for a in axes])
    hi = np.array([a.high for a in axes])
    logs = np.array([a.log for a in axes])
    lo_l, hi_l = np.log(np.where(logs, lo, 1.0)), np.log(np.where(logs, hi, 1.0))  # log axes have low > 0
    return np.where(logs, np.exp(lo_l + u * (hi_l - lo_l)), lo + u * (hi - lo))


@functools.partial(jax.jit, static_argnums=2)
def _uniforms(seed, episodes, n_axes: int):
    def one(e):
        k = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), e), SALT)
        return jnp.stack([jax.random.uniform(jax.random.fold_in(k, j)) for j in range(n_axes)])

    return jax.vmap(one)(episodes)


def model_axes(axes: tuple[Axis, ...]) -> tuple[Axis, ...]:
    """The axes that edit one model's fields (all but the size, which makes its own model)."""
    return tuple(a for a in axes if a.key in MODEL_KEYS)


def scale_column(axes: tuple[Axis, ...]) -> int | None:
    """Where the drawn size factor is among the axes, or None."""
    keys = [a.key for a in axes]
    return keys.index(SCALE) if SCALE in keys else None


def scaled_config(cfg: Config, factor: float, where: str) -> Config:
    """cfg with the object's half extents times `factor`, validated as a config (`where`
    names the episode in the error)."""
    if cfg.object.shape == "egg":
        raise ConfigError(f"randomize.{SCALE}: the egg's mesh is compiled into the program; sweep "
                          "object.half_extents_m as a grid axis instead")
    data = to_dict(cfg)
    data["object"]["half_extents_m"] = [float(h) * float(factor) for h in cfg.object.half_extents_m]
    try:
        return config_from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"randomize.{SCALE} = {factor:.4g} ({where}): {e}") from None


def _check_model_axes(axes) -> None:
    if any(a.key not in MODEL_KEYS for a in axes):
        raise ValueError(f"model edits take {MODEL_KEYS} only (the size makes its own model): pass model_axes(axes)")


def apply_mjx(model, axes: tuple[Axis, ...], values, geom: int, body: int):
    """This episode's mjx.Model with the drawn values (traceable: `values` (len(axes),))."""
    _check_model_axes(axes)
    for j, a in enumerate(axes):
        v = values[j]
        if a.key == "object.friction":
            model = model.replace(geom_friction=model.geom_friction.at[geom, 0].set(v))
        elif a.key == "object.mass_kg":
            ratio = v / model.body_mass[body]
            model = model.replace(body_mass=model.body_mass.at[body].set(v),
                                  body_inertia=model.body_inertia.at[body].multiply(ratio))
    return model


def apply_mj(m: mujoco.MjModel, axes: tuple[Axis, ...], values, geom: int, body: int) -> mujoco.MjModel:
    """A copy of the C MuJoCo model with the drawn values (the same edits as apply_mjx)."""
    _check_model_axes(axes)
    if not axes:
        return m
    m = copy.copy(m)
    for j, a in enumerate(axes):
        v = float(values[j])
        if a.key == "object.friction":
            m.geom_friction[geom, 0] = v
        elif a.key == "object.mass_kg":
            m.body_inertia[body] *= v / m.body_mass[body]
            m.body_mass[body] = v
    return m


def columns(axes: tuple[Axis, ...]) -> list[str]:
    return [f"randomize.{a.key}" for a in axes]

