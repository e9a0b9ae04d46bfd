"""Domain randomisation within one sweep point: values drawn per episode from the episode's
own key, each stored with the episode's row (`randomize.<key>`).

Sweep file:
    [randomize]
    "object.friction" = { low = 0.4, high = 2.0, log = true }      # a model field: edited per episode
    "object.mass_kg" = { low = 0.02, high = 0.2, log = true }
    "object.scale" = { low = 0.9, high = 1.1 }                     # a factor on the half extents
    "object.shape" = { choices = ["sphere", "egg"] }               # any config key with choices
    "gait.rotation_step_rad" = { low = 0.035, high = 0.175, signed = true }   # |v| in [low, high], +-
    "gait.cycles" = { low = 1, high = 6, integer = true }           # low..high inclusive
    "noise.object_pos_std_m" = { low = 0.0, high = 0.002 }          # any numeric config key
    "object.extent_m" = { low = 0.03, high = 0.07 }                 # the object's size and proportions:
    "object.aspect" = { low = 1.0, high = 1.6 }                     # see `geometry`
    "object.long_axis" = { choices = ["x", "y", "z"] }

A draw is u ~ U(0, 1) from fold_in(fold_in(fold_in(PRNGKey(seed), episode), SALT), axis), so
it depends on the sweep's seed, the episode index and the axis alone (not on the batch or
chunk size); a value is low + u (high - low) (log-uniform with `log`), a choice the
floor(u n)-th, an integer floor(low + u (high - low + 1)), a signed value -+ the magnitude
low + |2u - 1| (high - low) (negative for u < 1/2: the two signs mirror each other).

Where a value goes:
- friction and mass alone are edits of one model's fields (MJX: the batched mjx.Model leaves
  under vmap; C MuJoCo: an edited copy of the MjModel). Mass: body_mass and body_inertia
  (scaled by the mass ratio); MuJoCo's compile-time invweights stay those of the nominal mass.
  The grasp is the nominal object's (synthesised for the config's friction).
- any other key makes the episode its own config (`episode_config`), friction and mass then
  included: an object or grasp value its own model variant with its own grasp, synthesised
  for its own friction (synthesised on the host before the sweep
  runs; an episode with none is a counted no-grasp row with its drawn values), a traced value
  its own params row, any other value (gait.cycles, the gait preset, ...) its
  own compile group. The egg's mesh is compiled into MJX programs: on MJX every drawn egg
  size is its own group (C MuJoCo steps each episode's own MjModel).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_regrasp.config import Config, ConfigError, config_from_dict, sections, to_dict

SCALE = "object.scale"  # a factor on the object's half extents (not a config key)
MODEL_KEYS = ("object.friction", "object.mass_kg")  # edits of one model's fields (apply_mj/apply_mjx)
# the object's size and proportions (not config keys): `geometry` turns them into half extents
GEOMETRY_KEYS = ("object.extent_m", "object.aspect", "object.long_axis")
AXES_XYZ = ("x", "y", "z")
SALT = 2**30 + 17  # far from the cycle indices the episode folds into its own key


@dataclasses.dataclass(frozen=True)
class Axis:
    """A drawn value's key and range (uniform, or log-uniform with `log`; a whole number with
    `integer`; -+ the magnitude with `signed`), or its `choices`."""

    key: str
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    integer: bool = False
    signed: bool = False
    choices: tuple = ()


def _config_field(key: str):
    """The config's field for a dotted key, or None."""
    section, _, name = key.partition(".")
    cls = sections().get(section)
    return next((f for f in dataclasses.fields(cls) if f.name == name), None) if cls else None


def parse(table) -> tuple[Axis, ...]:
    """The sweep file's [randomize] table, validated (keys, kinds, ranges inside the config's bounds)."""
    if not isinstance(table, dict):
        raise ConfigError("randomize: expected a table of key = {low, high, log} or {choices = [...]}")
    axes = []
    for key, spec in table.items():
        axes.append(_parse_axis(key, spec))
    keys = [a.key for a in axes]
    if SCALE in keys and any(k in keys for k in GEOMETRY_KEYS):
        raise ConfigError(f"randomize: draw either {SCALE} or the object's extent/aspect, not both")
    if ("object.aspect" in keys or "object.long_axis" in keys) and "object.extent_m" not in keys:
        raise ConfigError("randomize: object.aspect and object.long_axis need object.extent_m (the size they shape)")
    return tuple(axes)


def _parse_axis(key, spec) -> Axis:
    where = f"randomize.{key}"
    field = _config_field(key)
    derived = key in (SCALE, *GEOMETRY_KEYS)
    scalar = field is not None and (field.type in ("float", "int", float, int) or field.metadata.get("choices")
                                    and field.type in ("str", str))
    if not derived and (not scalar or key.startswith(("sim.", "episode.", "hold."))):
        raise ConfigError(f"{where}: cannot be drawn per episode; choose a config key of the object, "
                          f"grasp, noise, controller, explore, estimator or gait sections, or one of "
                          f"{[SCALE, *GEOMETRY_KEYS]}")
    if not isinstance(spec, dict):
        raise ConfigError(f"{where}: expected {{low = ..., high = ...}} or {{choices = [...]}}")
    if "choices" in spec:
        allowed = AXES_XYZ if key == "object.long_axis" else (field.metadata.get("choices") if field else None)
        if allowed is None or set(spec) != {"choices"}:
            raise ConfigError(f"{where}: choices are for a key with choices (expected only {{choices = [...]}})")
        ch = spec["choices"]
        if not isinstance(ch, list) or not ch or any(c not in allowed for c in ch) or len(set(ch)) != len(ch):
            raise ConfigError(f"{where}: expected distinct choices from {list(allowed)}, got {ch!r}")
        return Axis(key, choices=tuple(ch))
    if key == "object.long_axis" or (field is not None and field.metadata.get("choices")):
        raise ConfigError(f"{where}: expected {{choices = [...]}}")
    extra = set(spec) - {"low", "high", "log", "integer", "signed"}
    if extra or not {"low", "high"} <= set(spec):
        raise ConfigError(f"{where}: expected {{low = ..., high = ..., log = false, integer = false, signed = false}}")
    lo, hi = spec["low"], spec["high"]
    flags = {k: spec.get(k, False) for k in ("log", "integer", "signed")}
    if not all(isinstance(v, bool) for v in flags.values()) or sum(flags.values()) > 1:
        raise ConfigError(f"{where}: log, integer and signed are true or false, at most one of them true")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
        raise ConfigError(f"{where}: expected numbers low < high, got {lo!r}, {hi!r}")
    if (flags["log"] or flags["signed"]) and lo < 0 or flags["log"] and lo == 0:
        raise ConfigError(f"{where}: log sampling needs low > 0, signed a magnitude low >= 0")
    is_int = field is not None and field.type in ("int", int)
    if flags["integer"] != is_int and not derived:
        why = "an integer key needs integer = true" if is_int else "integer = true is for integer keys"
        raise ConfigError(f"{where}: {why}")
    if flags["integer"] and (lo != int(lo) or hi != int(hi)):
        raise ConfigError(f"{where}: integer bounds must be whole numbers, got {lo!r}, {hi!r}")
    if derived:
        if lo <= 0 or (key == "object.aspect" and lo < 1.0):
            raise ConfigError(f"{where}: expected a factor low > 0" if key == SCALE else
                              f"{where}: expected low > 0" + (" and an aspect >= 1" if key == "object.aspect" else ""))
    else:
        section, name = key.split(".")
        for v in ((lo, hi) if not flags["signed"] else (-hi, -lo, lo, hi)):  # the config's own range check
            try:
                config_from_dict({section: {name: int(v) if flags["integer"] else float(v)}})
            except ConfigError as e:
                raise ConfigError(f"{where}: {e}") from None
    return Axis(key, float(lo), float(hi), **flags)


def draw(axes: tuple[Axis, ...], seed: int, episodes) -> np.ndarray:
    """(n, len(axes)) values for the episodes, from their keys (see the module docstring): an
    object array of floats, ints and choices (`numeric` takes the float columns)."""
    episodes = np.asarray(episodes, np.int64)
    out = np.empty((len(episodes), len(axes)), dtype=object)
    if not axes:
        return out
    u = np.asarray(_uniforms(seed, jnp.asarray(episodes), len(axes)), np.float64)
    for j, a in enumerate(axes):
        out[:, j] = _values(a, u[:, j])
    return out


def _values(a: Axis, u: np.ndarray) -> list:
    """Axis a's values of the uniform draws u (the module docstring's rules)."""
    if a.choices:
        return [a.choices[i] for i in np.minimum((u * len(a.choices)).astype(int), len(a.choices) - 1)]
    if a.integer:
        return [int(v) for v in np.minimum(np.floor(a.low + u * (a.high - a.low + 1)), a.high)]
    if a.signed:
        return list(np.copysign(a.low + np.abs(2.0 * u - 1.0) * (a.high - a.low), u - 0.5))
    if a.log:
        lo, hi = np.log(a.low), np.log(a.high)
        return list(np.exp(lo + u * (hi - lo)))
    return list(a.low + u * (a.high - a.low))


def numeric(drawn: np.ndarray, cols=None) -> np.ndarray:
    """The drawn values of numeric axes (`cols`, default all) as a float array."""
    return np.asarray(drawn if cols is None else drawn[:, cols], dtype=np.float64)


@functools.partial(jax.jit, static_argnums=2)
def _uniforms(seed, episodes, n_axes: int):
    def one(e):
        k = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), e), SALT)
        return jnp.stack([jax.random.uniform(jax.random.fold_in(k, j)) for j in range(n_axes)])

    return jax.vmap(one)(episodes)


def model_axes(axes: tuple[Axis, ...]) -> tuple[Axis, ...]:
    """The axes applied as edits of one model's fields: friction and mass, where nothing else
    is drawn (with any other drawn key each episode is its own config, built with them)."""
    if config_axes(axes):
        return ()
    return tuple(a for a in axes if a.key in MODEL_KEYS)


def config_axes(axes: tuple[Axis, ...]) -> tuple[Axis, ...]:
    """The axes that make an episode its own config (all but the model-field edits)."""
    return tuple(a for a in axes if a.key not in MODEL_KEYS)


CAPSULE_MIN_ASPECT = 1.05  # a capsule's half length must exceed its radius (its straight part)


def geometry(shape: str, extent_m: float, aspect: float = 1.0, long_axis: str = "y") -> list[float]:
    """The half extents (object.half_extents_m) of `shape` whose largest extent across is
    `extent_m` and whose largest over smallest extent is `aspect`:
    sphere (aspect unused); ellipsoid semi-axes L, sqrt(L S), S with L along `long_axis` (x is
    the turn axis) and the middle one on the first other axis; capsule and cylinder half length
    L, radius S (a capsule at least CAPSULE_MIN_ASPECT long); egg half length L, widest half
    width S; where L = extent_m / 2 and S = L / aspect."""
    big = extent_m / 2.0
    small = big / aspect
    if shape == "sphere":
        return [big] * 3
    if shape == "ellipsoid":
        i = AXES_XYZ.index(long_axis)
        rest = [k for k in range(3) if k != i]
        h = [0.0] * 3
        h[i], h[rest[0]], h[rest[1]] = big, math.sqrt(big * small), small
        return h
    if shape == "capsule":
        r = big / max(aspect, CAPSULE_MIN_ASPECT)
        return [r, r, big]
    return [small, small, big]  # cylinder, egg


def episode_config(cfg: Config, axes: tuple[Axis, ...], values, where: str) -> Config:
    """cfg with one episode's drawn values (`values`, one per axis as `draw` gives them): every
    config key set (friction and mass too: the episode's own model is built with them and its
    grasp synthesised for them, so no edits are left), the object's geometry made from
    extent/aspect/long axis, then scaled by a drawn object.scale. Validated as a config
    (`where` names the episode in the error)."""
    data = to_dict(cfg)
    drawn = {a.key: v for a, v in zip(axes, values)}
    for key, v in drawn.items():
        if key in GEOMETRY_KEYS or key == SCALE:
            continue
        section, name = key.split(".")
        data[section][name] = v
    obj = data["object"]
    if "object.extent_m" in drawn:
        obj["half_extents_m"] = geometry(obj["shape"], float(drawn["object.extent_m"]),
                                         float(drawn.get("object.aspect", 1.0)), drawn.get("object.long_axis", "y"))
    if SCALE in drawn:
        obj["half_extents_m"] = [float(h) * float(drawn[SCALE]) for h in obj["half_extents_m"]]
    try:
        return config_from_dict(data)
    except ConfigError as e:
        shown = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in drawn.items())
        raise ConfigError(f"randomize ({where}: {shown}): {e}") from None


def model_key(cfg: Config) -> str:
    """What makes a model variant: the object and grasp sections (json)."""
    d = to_dict(cfg)
    return json.dumps({"object": d["object"], "grasp": d["grasp"]}, sort_keys=True)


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



def as_dict(a: Axis) -> dict:
    """The axis as its sweep-file table (what `parse` reads back)."""
    if a.choices:
        return {"choices": list(a.choices)}
    return {"low": a.low, "high": a.high, "log": a.log} | {k: True for k in ("integer", "signed") if getattr(a, k)}
