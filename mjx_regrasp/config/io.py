"""Configs in and out: TOML files, dotted `--set` overrides, plain dicts.

    cfg = load_config("my.toml", overrides=["noise.force_std_n=0.2", "sim.impl='warp'"])
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mjx_regrasp.config.schema import Config, traced_in
from mjx_regrasp.config.validation import ConfigError


def leaves_impl_auto(data: Mapping[str, Any]) -> bool:
    """Whether a raw config dict (a file with its overrides, or a sweep's base) leaves
    sim.impl to auto: commands that cannot run on what auto picks choose for it. A malformed
    [sim] counts as auto here; building the config names the error."""
    sim = data.get("sim", {})
    return not isinstance(sim, Mapping) or sim.get("impl", "auto") == "auto"



def _build(cls, data: Mapping[str, Any], prefix: str):
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key {where}{unknown[0]}; allowed: {sorted(names)}")
    presets = getattr(cls, "_presets", None)
    preset = None if presets is None else data.get("preset", next(iter(presets)))
    if isinstance(preset, str) and preset in presets:  # anything else: the preset field's own check refuses it
        data = {**presets[preset], **data}  # the preset under the given keys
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


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """A TOML file as a dict; a missing or malformed file is a ConfigError naming it."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {p} is a folder; expected a TOML file")
    if not p.is_file():
        raise ConfigError(f"{what} {p} does not exist")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {p} is not a text (UTF-8) TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{what} {p}: invalid TOML: {e}") from None


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Config:
    """Defaults, then the TOML file (if any), then the dotted overrides."""
    data = {} if path is None else read_toml(path)
    return config_from_dict(data, overrides)


def flat_dict(cfg: Config) -> dict[str, Any]:
    """Every value of a config by its dotted key."""
    out = {}
    for section, fields in to_dict(cfg).items():
        out.update({f"{section}.{k}": v for k, v in fields.items()})
    return out


def static_values(cfg: Config) -> dict[str, Any]:
    """Every config value compiled into the episode program (all but the traced ones)."""
    return {k: v for k, v in flat_dict(cfg).items() if not traced_in(cfg, k)}
