"""Property-based fuzzing of the config and sweep-file parsers (hypothesis): whatever a user
writes, parsing gives a config (or a sweep) or a ConfigError naming the problem, never any
other exception, which the CLI would show as a traceback instead of exit 2."""

import dataclasses
import tomllib

import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mjx_regrasp.config import ConfigError, config_from_dict, load_config, sections
from mjx_regrasp.study.sweep_spec import load_sweep, parse_sweep

SECTIONS = sections()
FIELDS = {s: [f.name for f in dataclasses.fields(c) if not f.name.startswith("_")] for s, c in SECTIONS.items()}
KEYS = [f"{s}.{f}" for s, fs in FIELDS.items() for f in fs]

scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=8), st.sampled_from(["auto", "jax", "mujoco", "sphere", "egg", "th", "ff"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6),
                                                                                           inner, max_size=3),
                      max_leaves=8)
section_names = st.sampled_from(sorted(SECTIONS)) | st.text(max_size=6)
# a config dict: known sections with known or unknown fields, or anything at all
config_dicts = st.dictionaries(section_names, st.dictionaries(st.sampled_from(sum(FIELDS.values(), [])) |
                                                              st.text(max_size=6), values, max_size=4) | values,
                               max_size=4)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _parses_or_refuses(fn, *args):
    try:
        fn(*args)
    except ConfigError as e:
        assert str(e), "a ConfigError must say what is wrong"


@SETTINGS
@given(config_dicts)
@example({"gait": {"preset": []}})  # an unhashable preset name (found by this test): a ConfigError, not a TypeError
@example({"gait": {"preset": {"a": 1}}, "sim": {"impl": 3}})
def test_any_config_dict_builds_or_is_a_config_error(data):
    _parses_or_refuses(config_from_dict, data)


@SETTINGS
@given(st.lists(st.one_of(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), st.text(max_size=10)),
                          st.text(max_size=20)), max_size=4))
def test_any_override_text_builds_or_is_a_config_error(overrides):
    _parses_or_refuses(config_from_dict, {}, overrides)


sweep_docs = st.fixed_dictionaries({}, optional={
    "name": values, "base": config_dicts | values, "episodes_per_point": values, "seed": values,
    "chunk_size": values, "grid": st.lists(st.fixed_dictionaries({}, optional={
        "key": st.sampled_from(KEYS) | values, "keys": st.lists(st.sampled_from(KEYS), max_size=3) | values,
        "values": st.lists(values, max_size=4) | values}), max_size=3) | values,
    "random": st.fixed_dictionaries({}, optional={"samples": values, "axes": st.lists(st.fixed_dictionaries(
        {}, optional={"key": st.sampled_from(KEYS) | values, "low": values, "high": values, "log": values}),
        max_size=2) | values}) | values,
    "randomize": st.dictionaries(st.sampled_from(["object.friction", "object.mass_kg", "object.scale"]) |
                                 st.text(max_size=6), st.fixed_dictionaries({}, optional={
                                     "low": values, "high": values, "log": values}) | values, max_size=2) | values,
    "unknown": values})


@SETTINGS
@given(sweep_docs)
def test_any_sweep_document_parses_or_is_a_config_error(doc):
    _parses_or_refuses(parse_sweep, doc)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=64) | sweep_docs.map(lambda d: _toml_or_empty(d)))
def test_any_file_loads_or_is_a_config_error(tmp_path, content):
    f = tmp_path / "f.toml"
    f.write_bytes(content)
    _parses_or_refuses(load_config, f)
    _parses_or_refuses(load_sweep, f)


def _toml_or_empty(doc) -> bytes:
    """The document as TOML where TOML can hold it (no NaN keys, no mixed arrays), else b''."""
    try:
        text = tomli_w.dumps(doc)
        tomllib.loads(text)
        return text.encode()
    except (TypeError, ValueError, tomllib.TOMLDecodeError):
        return b""
