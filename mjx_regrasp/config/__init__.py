"""The experiment's description: frozen, validated sections loaded from TOML and dotted
overrides. Pure Python (no JAX): the world, the backends and the study read it; the
controller never does (it gets a `controller.ControllerSpec`).

    schema      the sections, their fields' types, ranges and docs; which are traced
    validation  the checks that run on construction (one message naming the key)
    io          TOML files, `--set a.b=value` overrides, plain dicts
"""

from mjx_regrasp.config.io import (
    config_from_dict,
    leaves_impl_auto,
    load_config,
    merge_overrides,
    parse_override,
    read_toml,
    static_values,
    to_dict,
)
from mjx_regrasp.config.schema import (
    FINGERS,
    MAX_VISION_LATENCY_CYCLES,
    Config,
    ControllerConfig,
    EpisodeConfig,
    EstimatorConfig,
    ExplorationConfig,
    GaitConfig,
    GraspConfig,
    HoldConfig,
    NoiseConfig,
    ObjectConfig,
    SimConfig,
    is_traced,
    sections,
    traced_fields,
    traced_in,
    traced_keys,
)
from mjx_regrasp.config.validation import ConfigError

__all__ = [
    "FINGERS", "MAX_VISION_LATENCY_CYCLES", "Config", "ConfigError", "ControllerConfig", "EpisodeConfig",
    "EstimatorConfig", "ExplorationConfig",
    "GaitConfig", "GraspConfig", "HoldConfig", "NoiseConfig", "ObjectConfig", "SimConfig", "config_from_dict",
    "is_traced", "leaves_impl_auto", "load_config", "merge_overrides", "parse_override", "read_toml", "sections",
    "static_values", "to_dict", "traced_fields", "traced_in", "traced_keys",
]
