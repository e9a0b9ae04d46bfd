"""Sweep files: parsing and validation, the parameter points, which points share a
compiled program, and the deterministic chunk plan. Nothing is compiled here: a bad file is refused
before anything is compiled or written.

Sweep file (TOML):
    name = "gains"
    episodes_per_point = 64
    seed = 0
    chunk_size = 256                # episodes per device call, or "auto" (by device, see AUTO_CHUNK)
    [base]                          # any Config keys (sections as in the config)
    gait = { cycles = 1 }
    [[grid]]                        # cartesian product of all grid axes
    key = "controller.kp_pos"
    values = [0.4, 0.8]
    [random]                        # optional: `samples` points, each axis drawn independently
    samples = 8
    [[random.axes]]
    key = "noise.force_std_n"
    low = 0.05
    high = 0.3
    log = false

Traced keys (config.py's `traced=True` fields: controller.*, noise.*, explore.* but N_max,
estimator and filter) are batched with vmap: all their points share one compile. Model keys
(object.*, grasp.*) are batched too when sim.impl is "jax" or "mujoco": each distinct model is compiled
by MuJoCo on the host and its differing mjx.Model leaves are stacked (models.ModelStack).
Any other key (gait, sim, episode; explore.max_cycles, estimator, filter) changes the
compiled program: points are grouped by those values, one compile per group. With
sim.impl = "warp" model keys are grouped as well.

Domain randomisation (`[randomize]`, randomize.py): the object's friction, mass and size
(`object.scale`, a factor on its half extents) drawn per episode from its key within every
point, applied as that episode's model fields (friction, mass) or its own model variant with
its own grasp (size).

Keys: every episode e of every point uses fold_in(PRNGKey(seed), e) with the file's `seed`
(it becomes every point's episode.seed, so episode.seed may not be set in base or an axis):
common random numbers across points, so points differ by their parameters, not their noise
draws; results do not depend on chunk or batch size beyond float32 rounding.

Overrides (`mjx-regrasp sweep FILE --set KEY=VALUE`): a config key means the base config
(`--set sim.impl=warp`), a sweep-file key keeps its name (`--set episodes_per_point=8`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mjx_regrasp.config import (
    ConfigError,
    config_from_dict,
    leaves_impl_auto,
    merge_overrides,
    read_toml,
    sections,
    static_values,
    traced_in,
)
from mjx_regrasp.world import randomize
from mjx_regrasp.world.scene import fastest_impl, resolve_impl

MODEL_SECTIONS = ("object", "grasp")
MODEL_BATCHED_IMPLS = ("jax", "mujoco")  # warp: one model per compiled program
SEED_KEY = "episode.seed"  # set from the sweep file's `seed` for every point


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """One grid axis: a key and its values, or (zipped) several keys set together, each value
    a list with one entry per key (`keys = ["object.shape", "object.half_extents_m"]`)."""

    key: str | tuple[str, ...]
    values: tuple

    @property
    def keys(self) -> tuple[str, ...]:
        return self.key if isinstance(self.key, tuple) else (self.key,)

    def assign(self, value) -> dict[str, Any]:
        return dict(zip(self.key, value)) if isinstance(self.key, tuple) else {self.key: value}


# a random axis ([random]: one draw per point) has the fields of a randomize axis ([randomize]:
# one draw per episode): key, low, high, log
RandomAxis = randomize.Axis


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    name: str
    base: dict
    grid: tuple[GridAxis, ...]
    random_axes: tuple[RandomAxis, ...]
    samples: int
    episodes_per_point: int
    seed: int
    chunk_size: int | str  # episodes per device call, or "auto"
    randomize: tuple = ()  # randomize.Axis: drawn per episode within every point

    def as_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "episodes_per_point": self.episodes_per_point,
                "seed": self.seed, "chunk_size": self.chunk_size,
                "grid": [{"keys": list(a.key), "values": [list(v) for v in a.values]} if isinstance(a.key, tuple)
                         else {"key": a.key, "values": list(a.values)} for a in self.grid],
                "random": {"samples": self.samples, "axes": [dataclasses.asdict(a) for a in self.random_axes]},
                "randomize": {a.key: randomize.as_dict(a) for a in self.randomize}}


def _int(d, key, lo, default=None):
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{key}: expected an integer, got {v!r}")
    if v < lo:
        raise ConfigError(f"{key}: expected >= {lo}, got {v!r}")
    return v


def _chunk_size(data) -> int | str:
    v = data.get("chunk_size", 64)
    if isinstance(v, str):
        if v != "auto":
            raise ConfigError(f'chunk_size: expected an integer >= 1 or "auto", got {v!r}')
        return v
    return _int(data, "chunk_size", 1, 64)


def _check_key(key: str, where: str) -> None:
    if len(key.split(".")) < 2:
        raise ConfigError(f"{where}: key {key!r} must be section.field")
    # unknown keys raise here; the value itself is validated per point later
    try:
        config_from_dict(merge_overrides({}, [f"{key}=0"]))
    except ConfigError as e:
        if "unknown key" in str(e) or "expected a table" in str(e):
            raise ConfigError(f"{where}: {e}") from None


def _check_not_seed(key: str, where: str) -> None:
    if key == SEED_KEY:
        raise ConfigError(f"{where}: {SEED_KEY} cannot be an axis; episodes_per_point gives the replicates, "
                          "the top-level `seed` seeds them")


def parse_sweep(data: dict[str, Any]) -> SweepSpec:
    allowed = {"name", "base", "grid", "random", "randomize", "episodes_per_point", "seed", "chunk_size"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"unknown sweep key {unknown[0]}; allowed: {sorted(allowed)}")
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("base: expected a table of config keys")
    config_from_dict(base)  # validate the base config
    if "seed" in base.get("episode", {}):
        raise ConfigError("base.episode.seed: set the sweep's top-level `seed` instead (it seeds every episode)")
    grid = []
    if not isinstance(data.get("grid", []), list):
        raise ConfigError("grid: expected a list of axes ([[grid]] tables)")
    for i, ax in enumerate(data.get("grid", [])):
        if not isinstance(ax, dict) or set(ax) - {"key", "keys", "values"} or len({"key", "keys"} & set(ax)) != 1:
            raise ConfigError(f"grid[{i}]: expected {{key = ..., values = [...]}} or "
                              "{keys = [...], values = [[...], ...]}")
        keys = ax.get("keys", [ax.get("key")])
        if "keys" in ax and (not isinstance(keys, list) or not keys or not all(isinstance(k, str) for k in keys)):
            raise ConfigError(f"grid[{i}]: keys must be a non-empty list of config keys")
        if not isinstance(keys[0], str):
            raise ConfigError(f"grid[{i}]: key must be a config key (section.field), got {keys[0]!r}")
        for k in keys:
            _check_key(k, f"grid[{i}]")
            _check_not_seed(k, f"grid[{i}]")
        vals = ax.get("values")
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"grid[{i}] ({', '.join(keys)}): values must be a non-empty list")
        seen = [json.dumps(v, sort_keys=True) for v in vals]
        twice = sorted({v for v in seen if seen.count(v) > 1})
        if twice:
            raise ConfigError(f"grid[{i}] ({', '.join(keys)}): the value {twice[0]} appears twice (two identical "
                              "points); list each value once")
        if "keys" in ax:
            bad = [v for v in vals if not isinstance(v, list) or len(v) != len(keys)]
            if bad:
                raise ConfigError(f"grid[{i}] ({', '.join(keys)}): every value must be a list of {len(keys)} "
                                  f"(one per key), got {bad[0]!r}")
            grid.append(GridAxis(tuple(keys), tuple(tuple(v) for v in vals)))
        else:
            grid.append(GridAxis(keys[0], tuple(vals)))
    rnd = data.get("random", {})
    if not isinstance(rnd, dict):
        raise ConfigError("random: expected a table")
    raxes = []
    if not isinstance(rnd.get("axes", []), list):
        raise ConfigError("random.axes: expected a list of axes ([[random.axes]] tables)")
    for i, ax in enumerate(rnd.get("axes", [])):
        if not isinstance(ax, dict) or set(ax) - {"key", "low", "high", "log"} or not isinstance(ax.get("key"), str):
            raise ConfigError(f"random.axes[{i}]: expected {{key = \"section.field\", low, high, log}}")
        _check_key(ax["key"], f"random.axes[{i}]")
        lo, hi = ax.get("low"), ax.get("high")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
            raise ConfigError(f"random.axes[{i}] ({ax['key']}): expected numbers low < high, got {lo!r}, {hi!r}")
        if ax.get("log", False) and lo <= 0:
            raise ConfigError(f"random.axes[{i}] ({ax['key']}): log sampling needs low > 0")
        _check_not_seed(ax["key"], f"random.axes[{i}]")
        raxes.append(RandomAxis(ax["key"], float(lo), float(hi), bool(ax.get("log", False))))
    samples = _int(rnd, "samples", 1, 1) if raxes else 0
    keys = [k for a in grid for k in a.keys] + [a.key for a in raxes]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"an axis key appears twice: {keys}")
    drawn = randomize.parse(data.get("randomize", {}))
    if drawn and "sim.impl" not in keys and leaves_impl_auto(base) and fastest_impl() == "warp":
        # auto: the fastest backend that draws model fields
        base = merge_overrides(base, ["sim.impl=jax"])
    return SweepSpec(
        name=str(data.get("name", "sweep")), base=base, grid=tuple(grid), random_axes=tuple(raxes),
        samples=samples, episodes_per_point=_int(data, "episodes_per_point", 1, 16),
        seed=_int(data, "seed", 0, 0),
        chunk_size=_chunk_size(data),
        randomize=drawn,
    )


def sweep_override(text: str) -> str:
    """One override syntax for the sweep command: a config key (`sim.impl=warp`,
    `gait.cycles=2`) sets the base config, as `--set` does for every other command; the
    sweep file's own keys (episodes_per_point, seed, chunk_size, name) keep their names;
    `base.` is accepted too."""
    key = text.split("=", 1)[0].strip()
    return f"base.{text.strip()}" if key.split(".")[0] in sections() else text


def _deep_merge(under: dict, over: dict) -> dict:
    out = dict(under)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_sweep(path: str | Path, overrides=(), base_config: str | Path | None = None) -> SweepSpec:
    """A sweep file with its overrides; `base_config` (a config TOML file) gives the base
    config's defaults, under the file's own [base]."""
    data = read_toml(path, "sweep file")
    if base_config is not None:
        base = data.get("base", {})
        if not isinstance(base, dict):
            raise ConfigError("base: expected a table of config keys")
        data = data | {"base": _deep_merge(read_toml(base_config), base)}
    return parse_sweep(merge_overrides(data, [sweep_override(o) for o in overrides]))


def n_points(spec: SweepSpec) -> int:
    """len(points(spec)), without making them."""
    return math.prod(len(a.values) for a in spec.grid) * max(spec.samples, 1)


def points(spec: SweepSpec) -> list[dict[str, Any]]:
    """Parameter points: the grid's cartesian product, times `samples` random draws."""
    grid = []
    for combo in itertools.product(*[a.values for a in spec.grid]):
        p = {}
        for a, v in zip(spec.grid, combo):
            p.update(a.assign(v))
        grid.append(p)
    if not spec.random_axes:
        return grid
    rng = np.random.default_rng(spec.seed)
    out = []
    for g in grid:
        for _ in range(spec.samples):
            p = dict(g)
            for a in spec.random_axes:
                u = rng.uniform()
                p[a.key] = float(math.exp(math.log(a.low) + u * (math.log(a.high) - math.log(a.low)))
                                 if a.log else a.low + u * (a.high - a.low))
            out.append(p)
    return out


def point_config(spec: SweepSpec, point: dict[str, Any]):
    overrides = [f"{SEED_KEY}={spec.seed}"] + [f"{k}={json.dumps(v)}" for k, v in point.items()]
    try:
        cfg = config_from_dict(merge_overrides(spec.base, overrides))
    except ConfigError as e:
        raise ConfigError(f"sweep point {point}: {e}") from None
    return resolve_impl(cfg)


def _signature(point: dict[str, Any], keep) -> tuple:
    return tuple(sorted((k, json.dumps(v)) for k, v in point.items() if keep(k)))


def static_signature(point: dict[str, Any], cfg, model_batched: bool = True) -> tuple:
    """The values that need their own compile: all but traced (and, if batched, model) keys
    (traced as the point's config `cfg` has them: config.traced_in)."""
    return _signature(point, lambda k: not traced_in(cfg, k)
                      and not (model_batched and k.split(".")[0] in MODEL_SECTIONS))


def model_signature(point: dict[str, Any]) -> tuple:
    return _signature(point, lambda k: k.split(".")[0] in MODEL_SECTIONS)


def distinct_variants(items) -> tuple[list, dict]:
    """(variant key, config) pairs -> the distinct variants' configs in order of first
    appearance, and each key's row among them."""
    first: dict = {}
    for key, cfg in items:
        first.setdefault(key, cfg)
    return list(first.values()), {key: i for i, key in enumerate(first)}


def group_variants(pts: list[dict], cfgs: list, point_ids: list[int]) -> tuple[list, dict[tuple, int]]:
    """A compile group's distinct model variants (object/grasp values) in order of first
    appearance, as configs, and each model signature's row among them."""
    return distinct_variants((model_signature(pts[p]), cfgs[p]) for p in point_ids)


@dataclasses.dataclass(frozen=True)
class Chunk:
    group: int
    index: int
    episodes: tuple[tuple[int, int], ...]  # (point, episode) pairs

    @property
    def name(self) -> str:
        return f"g{self.group:03d}_c{self.index:05d}.parquet"


# chunk_size = "auto": episodes per device and call. Measured on one H100 (docs/results.md):
# 38 episodes/s at 1024, 105 at 4096; on the 2-core CPU larger batches gain little.
AUTO_CHUNK = {"cpu": 64, "gpu": 4096, "cuda": 4096, "rocm": 4096, "tpu": 4096}


def resolve_chunk_size(spec: SweepSpec, manifest: dict, backend: str, n_devices: int) -> int:
    """The chunk size to plan with: the file's number; for "auto" the one a resumed store was
    planned with (chunk files are named by it), else AUTO_CHUNK for this backend x devices."""
    if spec.chunk_size != "auto":
        return int(spec.chunk_size)
    if manifest.get("chunk_size_resolved"):
        return int(manifest["chunk_size_resolved"])
    return AUTO_CHUNK.get(backend, AUTO_CHUNK["cpu"]) * n_devices


def structure_key(cfg) -> tuple:
    """What of the object changes an MJX model's structure, not just its numbers: the shape
    (the geom type, hence the collision functions), and for the egg mesh its vertices. C MuJoCo
    steps every episode's own MjModel: any objects share a program."""
    o = cfg.object
    if cfg.sim.impl == "mujoco":
        return ()
    return (o.shape, tuple(o.half_extents_m) if o.shape == "egg" else ())


def config_group_key(cfg) -> tuple:
    """What an episode's own config (drawn values) compiles into its program: every static
    value but the model sections' (batched), and the object's structure."""
    batched = cfg.sim.impl in MODEL_BATCHED_IMPLS
    static = {k: v for k, v in static_values(cfg).items()
              if not (batched and k.split(".")[0] in MODEL_SECTIONS) and k != SEED_KEY}
    return (json.dumps(static, sort_keys=True), structure_key(cfg))


def plan_chunks(spec: SweepSpec, pts: list[dict], cfgs=None, chunk_size: int | None = None,
                skip=frozenset(), skip_pairs=frozenset(), episode_cfgs=None) -> tuple[list[list], list[Chunk]]:
    """Deterministic chunking: points grouped by static signature and object structure,
    episodes in order. `cfgs` (the points' configs) tell which points run on warp (model keys
    not batched) and what each object's structure is; `chunk_size` overrides the spec's
    (needed when it is "auto"); points in `skip` and (point, episode) pairs in `skip_pairs`
    (no grasp, for the point's object or the episode's drawn size: sweep.run_sweep) get no
    chunks. With `episode_cfgs` (every episode its own config: drawn values) the (point,
    episode) pairs are grouped by their own configs' programs (config_group_key), each
    group's pairs in order."""
    size = chunk_size if chunk_size is not None else spec.chunk_size
    if not isinstance(size, int):
        raise ConfigError("plan_chunks: chunk_size 'auto' must be resolved first (resolve_chunk_size)")
    if episode_cfgs is not None:  # each pair by its own config's program
        by_key: dict[tuple, list] = {}
        for pi in range(len(pts)):
            for e in range(spec.episodes_per_point):
                if pi not in skip and (pi, e) not in skip_pairs:
                    by_key.setdefault(config_group_key(episode_cfgs[(pi, e)]), []).append((pi, e))
        group_points = pair_groups = list(by_key.values())
    else:  # points by their static signature, each point's episodes in order
        groups: dict[tuple, list[int]] = {}
        for i, p in enumerate(pts):
            if i in skip:
                continue
            cfg = cfgs[i] if cfgs is not None else point_config(spec, p)
            key = (static_signature(p, cfg, model_batched=cfg.sim.impl in MODEL_BATCHED_IMPLS), structure_key(cfg))
            groups.setdefault(key, []).append(i)
        group_points = list(groups.values())
        pair_groups = [[(pi, e) for pi in idx for e in range(spec.episodes_per_point) if (pi, e) not in skip_pairs]
                       for idx in group_points]
    chunks = [Chunk(g, c // size, tuple(pairs[c : c + size]))
              for g, pairs in enumerate(pair_groups) for c in range(0, len(pairs), size)]
    return group_points, chunks
