"""Sweeps: many noisy episodes over grids / random samples of config keys, chunk by chunk,
into a resumable results store with per-point statistics.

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

Traced keys (controller.*, noise.*, and explore.* but N_max, estimator and filter) are
batched with vmap: all their points share one compile. Model keys (object.*: radius, mass,
friction; grasp.*: start pose, grasp points) are batched too when sim.impl = "jax": each
distinct model is compiled by MuJoCo on the host, the mjx.Model leaves that differ are
stacked (scene.ModelStack) and every episode gets its model's leaves and its own initial
grasp under the same vmap. Any other key (gait, sim, episode; explore.max_cycles, estimator,
filter) changes the compiled program: points are grouped by those values, one compile per
group. With sim.impl = "warp" model keys are grouped as well.

Keys: every episode e of every point uses fold_in(PRNGKey(seed), e) with the file's `seed`
(it becomes every point's episode.seed, so episode.seed may not be set in base or an axis):
common random numbers across points, so points differ by their parameters, not their noise
draws; results do not depend on chunk or batch size beyond float32 rounding.

Store (DIR): chunks/*.parquet (one per finished chunk, written atomically), manifest.json,
and when all chunks are done episodes.parquet, summary.parquet and summary.csv.
"""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import json
import math
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, config_from_dict, merge_overrides, read_toml

TRACED_SECTIONS = ("controller", "noise", "explore")
TRACED_EXCEPT = ("explore.max_cycles", "explore.estimator", "explore.filter")  # change the program
MODEL_SECTIONS = ("object", "grasp")
SUCCESS = "meets_bounds"
SEED_KEY = "episode.seed"  # set from the sweep file's `seed` for every point


@dataclasses.dataclass(frozen=True)
class GridAxis:
    key: str
    values: tuple


@dataclasses.dataclass(frozen=True)
class RandomAxis:
    key: str
    low: float
    high: float
    log: bool = False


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

    def as_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "episodes_per_point": self.episodes_per_point,
                "seed": self.seed, "chunk_size": self.chunk_size,
                "grid": [{"key": a.key, "values": list(a.values)} for a in self.grid],
                "random": {"samples": self.samples, "axes": [dataclasses.asdict(a) for a in self.random_axes]}}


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
    allowed = {"name", "base", "grid", "random", "episodes_per_point", "seed", "chunk_size"}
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
    for i, ax in enumerate(data.get("grid", [])):
        if not isinstance(ax, dict) or set(ax) - {"key", "values"} or "key" not in ax:
            raise ConfigError(f"grid[{i}]: expected {{key = ..., values = [...]}}")
        _check_key(ax["key"], f"grid[{i}]")
        vals = ax.get("values")
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"grid[{i}] ({ax['key']}): values must be a non-empty list")
        grid.append(GridAxis(ax["key"], tuple(vals)))
        _check_not_seed(ax["key"], f"grid[{i}]")
    rnd = data.get("random", {})
    if not isinstance(rnd, dict):
        raise ConfigError("random: expected a table")
    raxes = []
    for i, ax in enumerate(rnd.get("axes", [])):
        if not isinstance(ax, dict) or set(ax) - {"key", "low", "high", "log"} or "key" not in ax:
            raise ConfigError(f"random.axes[{i}]: expected {{key, low, high, log}}")
        _check_key(ax["key"], f"random.axes[{i}]")
        lo, hi = ax.get("low"), ax.get("high")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
            raise ConfigError(f"random.axes[{i}] ({ax['key']}): expected numbers low < high, got {lo!r}, {hi!r}")
        if ax.get("log", False) and lo <= 0:
            raise ConfigError(f"random.axes[{i}] ({ax['key']}): log sampling needs low > 0")
        _check_not_seed(ax["key"], f"random.axes[{i}]")
        raxes.append(RandomAxis(ax["key"], float(lo), float(hi), bool(ax.get("log", False))))
    samples = _int(rnd, "samples", 1, 1) if raxes else 0
    keys = [a.key for a in grid] + [a.key for a in raxes]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"an axis key appears twice: {keys}")
    return SweepSpec(
        name=str(data.get("name", "sweep")), base=base, grid=tuple(grid), random_axes=tuple(raxes),
        samples=samples, episodes_per_point=_int(data, "episodes_per_point", 1, 16),
        seed=_int(data, "seed", 0, 0),
        chunk_size=_chunk_size(data),
    )


def load_sweep(path: str | Path, overrides=()) -> SweepSpec:
    return parse_sweep(merge_overrides(read_toml(path, "sweep file"), overrides))


def points(spec: SweepSpec) -> list[dict[str, Any]]:
    """Parameter points: the grid's cartesian product, times `samples` random draws."""
    grid = [dict(zip([a.key for a in spec.grid], combo)) for combo in itertools.product(*[a.values for a in spec.grid])]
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
        return config_from_dict(merge_overrides(spec.base, overrides))
    except ConfigError as e:
        raise ConfigError(f"sweep point {point}: {e}") from None


def _signature(point: dict[str, Any], keep) -> tuple:
    return tuple(sorted((k, json.dumps(v)) for k, v in point.items() if keep(k)))


def is_traced(key: str) -> bool:
    return key.split(".")[0] in TRACED_SECTIONS and key not in TRACED_EXCEPT


def static_signature(point: dict[str, Any], model_batched: bool = True) -> tuple:
    """The values that need their own compile: all but traced (and, if batched, model) keys."""
    return _signature(point, lambda k: not is_traced(k) and not (model_batched and k.split(".")[0] in MODEL_SECTIONS))


def model_signature(point: dict[str, Any]) -> tuple:
    return _signature(point, lambda k: k.split(".")[0] in MODEL_SECTIONS)


@dataclasses.dataclass(frozen=True)
class Chunk:
    group: int
    index: int
    episodes: tuple[tuple[int, int], ...]  # (point, episode) pairs

    @property
    def name(self) -> str:
        return f"g{self.group:03d}_c{self.index:05d}.parquet"


# chunk_size = "auto": episodes per device and call. Measured on one H100 (benchmarks/results/
# h100_20261214): 38 episodes/s at 1024, 105 at 4096; on the 2-core CPU larger batches gain little.
AUTO_CHUNK = {"cpu": 64, "gpu": 4096, "cuda": 4096, "rocm": 4096, "tpu": 4096}


def resolve_chunk_size(spec: SweepSpec, manifest: dict, backend: str, n_devices: int) -> int:
    """The chunk size to plan with: the file's number; for "auto" the one a resumed store was
    planned with (chunk files are named by it), else AUTO_CHUNK for this backend x devices."""
    if spec.chunk_size != "auto":
        return int(spec.chunk_size)
    if manifest.get("chunk_size_resolved"):
        return int(manifest["chunk_size_resolved"])
    return AUTO_CHUNK.get(backend, AUTO_CHUNK["cpu"]) * n_devices


def plan_chunks(spec: SweepSpec, pts: list[dict], cfgs=None,
                chunk_size: int | None = None) -> tuple[list[list[int]], list[Chunk]]:
    """Deterministic chunking: points grouped by static signature, episodes in order.
    `cfgs` (the points' configs) tell which points run on warp (model keys not batched);
    `chunk_size` overrides the spec's (needed when it is "auto")."""
    size = chunk_size if chunk_size is not None else spec.chunk_size
    if not isinstance(size, int):
        raise ConfigError("plan_chunks: chunk_size 'auto' must be resolved first (resolve_chunk_size)")
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(pts):
        impl = cfgs[i].sim.impl if cfgs is not None else point_config(spec, p).sim.impl
        groups.setdefault(static_signature(p, model_batched=impl == "jax"), []).append(i)
    group_points = list(groups.values())
    chunks = []
    for g, idx in enumerate(group_points):
        pairs = [(pi, e) for pi in idx for e in range(spec.episodes_per_point)]
        for c in range(0, len(pairs), size):
            chunks.append(Chunk(g, c // size, tuple(pairs[c : c + size])))
    return group_points, chunks


# ----------------------------------------------------------------- statistics


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    from scipy import stats

    if n == 0:
        return (math.nan, math.nan)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mean_interval(x: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    from scipy import stats

    x = np.asarray(x, float)
    n = x.size
    if n == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if n < 2:
        return (m, math.nan, math.nan)
    se = float(x.std(ddof=1) / math.sqrt(n))
    if se == 0:
        return (m, m, m)
    lo, hi = stats.t.interval(confidence, n - 1, loc=m, scale=se)
    return (m, float(lo), float(hi))


def summarize(episodes, axis_keys: list[str]):
    """Per point: n, drops, divergences, success and drop rates (Wilson 95 %), metric means (t 95 %)
    over held episodes only (dropped or diverged ones are counted, never averaged)."""
    import pandas as pd

    metric_cols = [c for c in episodes.columns if c not in {"point", "episode", "seed", *axis_keys}
                   and c not in {"dropped", "diverged", SUCCESS}]
    rows = []
    for p, df in episodes.groupby("point", sort=True):
        held = ~(df["dropped"] | df["diverged"])
        row = {"point": p, **{k: df[k].iloc[0] for k in axis_keys}, "n": len(df),
               "dropped": int(df["dropped"].sum()), "diverged": int(df["diverged"].sum()), "held": int(held.sum())}
        k = int((df[SUCCESS] & held).sum())
        lo, hi = wilson_interval(k, len(df))
        row.update({"success_rate": k / len(df), "success_ci_low": lo, "success_ci_high": hi})
        lo, hi = wilson_interval(row["dropped"], len(df))
        row.update({"drop_rate": row["dropped"] / len(df), "drop_ci_low": lo, "drop_ci_high": hi})
        for c in metric_cols:
            m, lo, hi = mean_interval(df.loc[held, c].to_numpy())
            row.update({f"{c}_mean": m, f"{c}_ci_low": lo, f"{c}_ci_high": hi})
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------- runner


def git_commit() -> str | None:
    """HEAD of the checkout this package runs from, "+dirty" if it has uncommitted changes;
    None outside a git checkout (an installed wheel)."""
    here = Path(__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=here).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
    except Exception:
        return None


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    tmp.replace(path)


def _write_json(path: Path, doc: dict) -> None:
    _write_atomic(path, lambda p: p.write_text(json.dumps(doc, indent=1, default=str)))


def prepare_dir(out: Path, resume: bool, spec: SweepSpec) -> dict:
    """Refuse to overwrite; on resume, check that the store belongs to the same sweep."""
    manifest_path = out / "manifest.json"
    if out.exists() and any(out.iterdir()):
        if not resume:
            raise ConfigError(f"{out} exists; pass --resume to continue it, or choose a new directory")
        if not manifest_path.is_file():
            raise ConfigError(f"{out} is not a sweep store (no manifest.json)")
        manifest = json.loads(manifest_path.read_text())
        if manifest["spec"] != json.loads(json.dumps(spec.as_dict())):
            raise ConfigError(f"{out} holds a different sweep; --resume needs the same sweep file and overrides")
        return manifest
    return {}


def run_sweep(spec: SweepSpec, out: Path, resume: bool = False, progress: bool = True,
              after_chunk=None, programs: dict | None = None) -> Path:
    """Run (or resume) a sweep into `out`. `after_chunk(i)` is a test hook.

    `programs`: a dict the caller keeps between calls in one process (a notebook, a test
    module). A group whose program is the same as an earlier one (same non-traced config,
    same model variants, same chunk shape and devices: `program_key`) reuses that compiled
    episode function instead of tracing and compiling it again. JAX's persistent cache
    cannot do this within a process: a second lowering names its private functions
    differently, so it gets another cache key."""
    import jax
    import jax.numpy as jnp
    import mujoco
    import pandas as pd
    from tqdm import tqdm

    from . import __version__
    from .controller import Params
    from .episode import metrics
    from .sensors import NoiseParams

    pts = points(spec)
    cfgs = [point_config(spec, p) for p in pts]  # every point validated before anything is written
    manifest = prepare_dir(out, resume, spec)
    chunk_size = resolve_chunk_size(spec, manifest, jax.default_backend(), len(jax.devices()))
    group_points, chunks = plan_chunks(spec, pts, cfgs, chunk_size)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.UTC).isoformat()
    manifest = manifest or {
        "spec": json.loads(json.dumps(spec.as_dict())), "points": pts, "package_version": __version__,
        "git_commit": git_commit(), "jax": jax.__version__, "mujoco": mujoco.__version__,
        "device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(), "started": now,
        "chunks_total": len(chunks), "chunks_done": [], "chunk_size_resolved": chunk_size,
    }
    manifest.setdefault("resumed", [])
    if resume:
        manifest["resumed"].append(now)
    done = {c.name for c in chunks if (out / "chunks" / c.name).is_file()}
    manifest["chunks_done"] = sorted(done)
    _write_json(out / "manifest.json", manifest)
    axis_keys = list(pts[0].keys()) if pts else []
    todo = [c for c in chunks if c.name not in done]
    bar = tqdm(total=sum(len(c.episodes) for c in chunks), initial=sum(len(c.episodes) for c in chunks
               if c.name in done), unit="ep", disable=not progress, desc=spec.name)
    compiled: dict[int, Any] = {}
    manifest["compile_groups"] = len(group_points)
    n_dev = len(jax.devices())
    # one shape for every chunk (one compile), no larger than the longest chunk needs, and
    # the same number of episodes on every device
    longest = max((len(c.episodes) for c in chunks), default=1)
    padded = -(-longest // n_dev) * n_dev
    manifest["devices"] = n_dev
    # traced parameters once per point (leading axis: points); each chunk gathers its rows
    stack = lambda xs: jax.tree.map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
    point_params = stack([Params.from_config(c) for c in cfgs])
    point_noise = stack([NoiseParams.from_config(c.noise) for c in cfgs])
    point_models = [model_signature(p) for p in pts]  # selects each episode's model variant
    for n_chunk, chunk in enumerate(todo):
        g = chunk.group
        if g not in compiled:
            compiled[g] = reuse_program(programs, program_key(cfgs, pts, group_points[g], padded, n_dev),
                                        lambda g=g: _compile_group(cfgs, pts, group_points[g], padded))
        fn, inputs = compiled[g]
        cfg = cfgs[group_points[g][0]]
        pairs = list(chunk.episodes)
        pad = padded - len(pairs)
        pairs_padded = pairs + [pairs[-1]] * pad  # constant shapes: one compile per group
        rows = jnp.asarray([p for p, _ in pairs_padded])
        take = lambda tree, rows=rows: jax.tree.map(lambda a: a[rows], tree)  # noqa: E731
        acc = fn(jnp.asarray([e for _, e in pairs_padded]), take(point_params), take(point_noise),
                 *inputs([point_models[p] for p, _ in pairs_padded]))
        if jax.process_count() > 1:  # multi-host: every process computes its shards; gather them
            from jax.experimental import multihost_utils

            acc = multihost_utils.process_allgather(acc, tiled=True)
        if jax.process_index() != 0:  # only the first process writes the store
            bar.update(len(pairs))
            continue
        n_real = len(pairs)
        m = metrics(jax.tree.map(lambda a, n=n_real: a[:n], acc), cfg)
        df = pd.DataFrame({"point": [p for p, _ in pairs], "episode": [e for _, e in pairs],
                           "seed": spec.seed})
        for k in axis_keys:
            df[k] = [pts[p][k] for p, _ in pairs]
        for k, v in m.items():
            df[k] = np.asarray(v)
        _write_atomic(out / "chunks" / chunk.name, lambda p, df=df: df.to_parquet(p, index=False))
        manifest["chunks_done"] = sorted(set(manifest["chunks_done"]) | {chunk.name})
        _write_json(out / "manifest.json", manifest)
        bar.update(len(pairs))
        if after_chunk is not None:
            after_chunk(n_chunk)
    bar.close()
    finalize(out, axis_keys)
    manifest["finished"] = datetime.datetime.now(datetime.UTC).isoformat()
    _write_json(out / "manifest.json", manifest)
    return out


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def _static_values(cfg) -> dict:
    """Every config value that is compiled into the episode program (not a traced input)."""
    from .config import to_dict

    return {k: v for k, v in _flatten(to_dict(cfg)).items() if not is_traced(k)}


def program_key(cfgs, pts, point_ids: list[int], padded: int, n_devices: int) -> str:
    """What a group's compiled program depends on: every non-traced config value (the
    group shares them), its model variants in order, the chunk shape and the device count."""
    variants = list(dict.fromkeys(json.dumps(model_signature(pts[p])) for p in point_ids))
    return json.dumps({"static": _static_values(cfgs[point_ids[0]]), "variants": variants, "padded": padded,
                       "devices": n_devices}, sort_keys=True)


def batch_program_key(cfg, batch: int) -> str:
    """`experiments.run_batch`'s program: every non-traced config value and the batch size."""
    return json.dumps({"static": _static_values(cfg), "batch": batch}, sort_keys=True)


def reuse_program(programs: dict | None, key: str, build):
    """programs[key], built (and kept, if `programs` is a dict) on first use."""
    prog = None if programs is None else programs.get(key)
    if prog is None:
        prog = build()
        if programs is not None:
            programs[key] = prog
    return prog


def _compile_group(cfgs, pts, point_ids: list[int], padded: int):
    """One jitted, vmapped, sharded episode function for a group of points, and a function
    from a chunk's model signatures (one per episode) to its per-episode inputs besides
    (episode, params, noise).

    jax: every distinct model of the group (object/grasp values) is compiled by MuJoCo and
    stacked; each episode builds its initial grasp from its own model. warp: one model."""
    import jax

    from . import scene as scene_mod
    from .episode import Episode

    cfg = cfgs[point_ids[0]]
    shard = episode_sharding(cfg.sim.impl)
    put = (lambda x: x) if shard is None else (lambda x: jax.device_put(x, shard))
    if cfg.sim.impl != "jax":
        sc = scene_mod.make_scene(cfg)
        ep = Episode(sc, cfg)

        def run_one(e, params, noise, d):
            return ep.run(d, e, params, noise)[0].acc

        d0 = put(scene_mod.reset(sc, padded))
        fn = jax.jit(jax.vmap(run_one), in_shardings=shard, out_shardings=shard)
        return fn, lambda _signatures: (d0,)
    rows: dict[tuple, int] = {}
    scenes = []
    for p in point_ids:
        key = model_signature(pts[p])
        if key not in rows:
            rows[key] = len(scenes)
            scenes.append(scene_mod.make_scene(cfgs[p]))
    models = scene_mod.stack_models(scenes)
    sc = scenes[0]
    ep = Episode(sc, cfg)  # the controller and schedule do not depend on model keys

    def run_one(e, params, noise, leaves, qpos0, ctrl0):
        model = models.build(leaves)
        d = scene_mod.initial_data(sc, model, qpos0, ctrl0)
        return ep.run(d, e, params, noise, model=model, ctrl0=ctrl0)[0].acc

    fn = jax.jit(jax.vmap(run_one), in_shardings=shard, out_shardings=shard)
    return fn, lambda signatures: put(models.select([rows[k] for k in signatures]))


def episode_sharding(impl: str):
    """Shard the episode (leading) axis over every local device: one Mesh axis, NamedSharding
    under jit (not pmap). None on a single device. Multi-host: call
    jax.distributed.initialize() first and jax.devices() spans all hosts (see README)."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = jax.devices()
    if len(devices) == 1:
        return None
    if impl == "warp":
        raise ConfigError("sim.impl='warp' runs on one device per process here; run one process per GPU")
    mesh = Mesh(np.array(devices), ("episodes",))
    return NamedSharding(mesh, PartitionSpec("episodes"))


def finalize(out: Path, axis_keys: list[str]) -> None:
    import pandas as pd

    files = sorted((out / "chunks").glob("*.parquet"))
    episodes = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    episodes = episodes.sort_values(["point", "episode"]).reset_index(drop=True)
    if episodes.duplicated(["point", "episode"]).any():
        raise RuntimeError(f"{out}: duplicated episodes in the chunk files")
    _write_atomic(out / "episodes.parquet", lambda p: episodes.to_parquet(p, index=False))
    summary = summarize(episodes, axis_keys)
    _write_atomic(out / "summary.parquet", lambda p: summary.to_parquet(p, index=False))
    _write_atomic(out / "summary.csv", lambda p: summary.to_csv(p, index=False))
