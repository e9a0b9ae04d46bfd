"""Type and range validation of config sections from their fields' metadata.

Every numeric range lives in the field's metadata (`bounds`), not in comments, so a bad value
fails with one message naming the dotted key and what is allowed. This is the package's own
(about 80 lines over the standard library's dataclasses): pydantic would still need code of
its own for the dotted keys, the ranges' messages, TOML overrides and the traced/static
metadata, and the package would gain a dependency for no less code.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any


class ConfigError(ValueError):
    """A configuration key is unknown, of the wrong type or out of range."""


def field(default, lo=None, hi=None, *, lo_open=False, hi_open=False, choices=None, traced=False, doc=""):
    meta = {"bounds": (lo, hi, lo_open, hi_open), "choices": choices, "traced": traced, "doc": doc}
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
        else:
            elem_types = list(args)
            if len(value) != len(elem_types):
                raise ConfigError(f"{key}: expected a list of {len(elem_types)} values, got {len(value)}")
        return tuple(_check_scalar(f"{key}[{i}]", v, t, meta) for i, (v, t) in enumerate(zip(value, elem_types)))
    return _check_scalar(key, value, ftype, meta)


class Section:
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

