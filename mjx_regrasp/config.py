"""Frozen, validated configuration loaded from TOML and overridable by dotted keys.

Every numeric range lives here, in each field's metadata (`bounds`), not in comments,
so a bad value fails with one message naming the key and what is allowed.

    cfg = load_config("my.toml", overrides=["noise.force_std_n=0.2", "sim.impl='warp'"])
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

FINGERS = ("th", "ff", "mf", "rf")  # the paper's T, F, M, R


class ConfigError(ValueError):
    """A configuration key is unknown, of the wrong type or out of range."""


def _field(default, lo=None, hi=None, *, lo_open=False, hi_open=False, choices=None, doc=""):
    meta = {"bounds": (lo, hi, lo_open, hi_open), "choices": choices, "doc": doc}
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed in frozen configs")
    return dataclasses.field(default=default, metadata=meta)


def _check_scalar(key: str, value: Any, ftype: Any, meta: Mapping[str, Any]) -> Any:
    if ftype is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if ftype is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
    elif ftype is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    elif ftype is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{key}: expected one of {list(choices)}, got {value!r}")
    lo, hi, lo_open, hi_open = meta.get("bounds", (None, None, False, False))
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise ConfigError(f"{key}: expected {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise ConfigError(f"{key}: expected {'<' if hi_open else '<='} {hi}, got {value!r}")
    return value


def _check_value(key: str, value: Any, ftype: Any, meta: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(ftype)
    if origin is tuple:
        args = typing.get_args(ftype)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            elem_types = [args[0]] * len(value)
            if not value:
                raise ConfigError(f"{key}: expected a non-empty list")
        else:
            elem_types = list(args)
            if len(value) != len(elem_types):
                raise ConfigError(f"{key}: expected a list of {len(elem_types)} values, got {len(value)}")
        return tuple(_check_scalar(f"{key}[{i}]", v, t, meta) for i, (v, t) in enumerate(zip(value, elem_types)))
    return _check_scalar(key, value, ftype, meta)


class _Section:
    """Mixin: type and range validation from field metadata, run on construction."""

    def __post_init__(self):
        hints = typing.get_type_hints(type(self))
        prefix = getattr(type(self), "_key", type(self).__name__)
        for f in dataclasses.fields(self):
            if f.name.startswith("_"):
                continue
            ftype = hints[f.name]
            if dataclasses.is_dataclass(ftype):
                continue
            checked = _check_value(f"{prefix}.{f.name}", getattr(self, f.name), ftype, f.metadata)
            object.__setattr__(self, f.name, checked)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; sections override this."""


@dataclasses.dataclass(frozen=True)
class SimConfig(_Section):
    _key = "sim"
    impl: str = _field("jax", choices=("jax", "warp"), doc="MJX backend")
    timestep_s: float = _field(0.002, 1e-4, 0.01, doc="physics step")
    substeps: int = _field(5, 1, 100, doc="physics steps per control cycle")
    solver_iterations: int = _field(20, 1, 200)
    ls_iterations: int = _field(10, 1, 100)
    contacts_per_world: int = _field(24, 1, 512, doc="warp: contact slots per episode")
    constraints_per_world: int = _field(192, 1, 4096, doc="warp: constraint rows per episode")

    @property
    def control_dt_s(self) -> float:
        return self.timestep_s * self.substeps


@dataclasses.dataclass(frozen=True)
class ObjectConfig(_Section):
    _key = "object"
    radius_m: float = _field(0.025, 0.015, 0.04, doc="sphere radius (the paper: 5 cm diameter)")
    mass_kg: float = _field(0.05, 0.001, 0.5)
    friction: float = _field(1.0, 0.05, 3.0, doc="sliding friction coefficient")
    torsional_friction_m: float = _field(0.005, 0.0, 0.05)
    rolling_friction_m: float = _field(1e-4, 0.0, 0.01)


@dataclasses.dataclass(frozen=True)
class GraspConfig(_Section):
    """Where the object starts and where each fingertip first touches it (paper: known)."""

    _key = "grasp"
    object_pos_palm_m: tuple[float, float, float] = _field((0.015, -0.05, 0.12), -0.2, 0.2)
    # contact directions from the object centre, as angles about the palm y axis from +z
    # towards +x, in FINGERS order (th, ff, mf, rf): fingers on the far side, thumb opposed
    azimuth_rad: tuple[float, float, float, float] = _field((math.pi, 0.65, 0.0, -0.65), -7.0, 7.0)
    squeeze_m: float = _field(0.002, 0.0, 0.01, doc="servo target inside the surface: the initial grip")
    ik_tolerance_m: float = _field(1e-4, 1e-7, 1e-2, doc="grasp solution must reach its points this well")


@dataclasses.dataclass(frozen=True)
class NoiseConfig(_Section):
    """Gaussian sensor noise (the paper: 0.3 cm on contact positions, 0.1 on forces)."""

    _key = "noise"
    contact_pos_std_m: float = _field(0.003, 0.0, 0.05)
    force_std_n: float = _field(0.1, 0.0, 5.0)
    object_pos_std_m: float = _field(0.0, 0.0, 0.05)
    object_rot_std_rad: float = _field(0.0, 0.0, 0.5)
    joint_angle_std_rad: float = _field(0.0, 0.0, 0.2)
    touch_threshold_n: float = _field(0.0, 0.0, 1.0, doc="a contact counts when its true normal force exceeds this")


@dataclasses.dataclass(frozen=True)
class HoldConfig(_Section):
    """The main job of the simulation core: grasp, release, hold with fixed servo targets."""

    _key = "hold"
    batch: int = _field(8, 1, 1_000_000)
    fixed_cycles: int = _field(20, 0, 100_000, doc="control cycles with the object welded")
    hold_cycles: int = _field(50, 1, 100_000, doc="control cycles after release")
    seed: int = _field(0, 0, 2**31 - 1)
    drop_distance_m: float = _field(0.02, 1e-4, 1.0, doc="object moved this far after release: dropped")


@dataclasses.dataclass(frozen=True)
class Config(_Section):
    _key = "config"
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    object: ObjectConfig = dataclasses.field(default_factory=ObjectConfig)
    grasp: GraspConfig = dataclasses.field(default_factory=GraspConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    hold: HoldConfig = dataclasses.field(default_factory=HoldConfig)


def _build(cls, data: Mapping[str, Any], prefix: str):
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key {where}{unknown[0]}; allowed: {sorted(names)}")
    kwargs = {}
    for name, value in data.items():
        ftype = hints[name]
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _build(ftype, value, key) if dataclasses.is_dataclass(ftype) else value
    return cls(**kwargs)


def to_dict(cfg) -> dict[str, Any]:
    """Plain nested dict (lists for tuples): TOML/JSON-ready."""

    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v) if not f.name.startswith("_")}
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


def parse_override(text: str) -> tuple[list[str], Any]:
    """`a.b=value` with a TOML value; a bare word is taken as a string."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def merge_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A new nested dict with the dotted overrides applied (the input is not changed)."""
    out = _deep_copy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for part in path[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override {text!r}: {part} is not a table")
            node = child
        node[path[-1]] = value
    return out


def _deep_copy(d):
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def config_from_dict(data: Mapping[str, Any], overrides: Sequence[str] = ()) -> Config:
    return _build(Config, merge_overrides(dict(data), overrides), "")


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Config:
    """Defaults, then the TOML file (if any), then the dotted overrides."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file {p} does not exist")
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"config file {p}: invalid TOML: {e}") from e
    return config_from_dict(data, overrides)


def replace(cfg, **changes):
    """dataclasses.replace that re-runs validation (frozen configs stay valid)."""
    return dataclasses.replace(cfg, **changes)
