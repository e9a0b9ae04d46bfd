"""Gains chosen by optimisation (`mjx-regrasp tune FILE --out DIR`): evolution strategies on
batched noisy episodes drawn from a stated distribution, with an optax optimiser.

Tune file (TOML; sweeps/tune.toml is the shipped one):
    name = "tune"
    distribution = "benchmark.toml"  # a sweep file (relative to this file): its [base], [randomize], chunk_size
    seed = 0                         # the tuning seed: every iteration's episodes are drawn from it
    iterations = 20
    pairs = 8                        # antithetic perturbations per iteration
    episodes = 32                    # episodes per candidate per iteration, the same for every candidate
    sigma = 0.3                      # perturbation std in the unconstrained coordinates
    learning_rate = 0.1              # adam
    validation_episodes = 512        # tuned against defaults, on the distribution file's seed
    [score]                          # per episode, over the episodes where a grasp exists
    held = 1.0                       # + held (neither dropped nor diverged)
    within_bounds = 1.0              # + within both bounds
    error = 0.5                      # - the mean of the two pose errors over their bounds, each capped
    error_cap = 4.0                  #   at error_cap bounds and divided by it (a lost episode: 1)
    [[params]]                       # traced controller, explore or estimator keys
    key = "controller.grip_force_n"
    low = 1.0
    high = 4.0
    log = true                       # optional: the search coordinate is log(value)

One iteration i: eps (pairs, D) ~ N(0, I) from fold_in(PRNGKey(seed), SALT, i); the candidates
are the centre z and z +- sigma eps_j, in unconstrained coordinates z, value = low + (high -
low) * sigmoid(z) (of the logs where log): every candidate lies within its bounds. They run as
one sweep (one point a candidate) on the iteration's episodes (sweep seed
`iteration_seed(seed, i)`): every candidate meets the same objects, tasks and noise draws
(common random numbers). Each candidate's fitness is its mean episode score; the 2 * pairs
perturbed fitnesses are rank-normalised (centred ranks in [-1/2, 1/2]), the ascent direction
is g = sum_j (u_j+ - u_j-) eps_j / (2 pairs sigma), and adam steps z along it.

The run is a folder: tune.json (the resolved spec), state.json (the checkpoint after every
iteration: z, the optimiser's state, the history), iterations/NNNN (each iteration's sweep
store), history.csv and learning_curve.png, then validation/ (a sweep of the defaults and the
tuned values on the validation seed), report.json and, where the tuned values win (the paired
difference of the score has its 95 % interval above zero), proposed.toml. `--resume` continues
after any interruption with the same results.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
from scipy import stats as sps
from tqdm import tqdm

from mjx_regrasp.config import ConfigError, config_from_dict, is_traced, merge_overrides, read_toml
from mjx_regrasp.study import store, sweep
from mjx_regrasp.study.benchmark import BENCHMARK_FILE, outcomes, rates
from mjx_regrasp.study.stats import mean_interval
from mjx_regrasp.study.sweep_spec import GridAxis, SweepSpec, load_sweep, sweep_override

TUNABLE_SECTIONS = ("controller", "explore", "estimator")  # the controller's own numbers, not the world's
SALT = 0x7E5  # the perturbations' stream, apart from every episode's
Z_MAX = 6.0  # |z| limit: sigmoid(6) = 0.9975 of the range (a candidate never sits on a bound)
SPEC_KEYS = {"name", "distribution", "seed", "iterations", "pairs", "episodes", "sigma", "learning_rate",
             "validation_episodes", "score", "params"}
SCORE_KEYS = ("held", "within_bounds", "error", "error_cap")


@dataclasses.dataclass(frozen=True)
class Param:
    """One tuned key and its bounds; `log`: searched in log(value)."""

    key: str
    low: float
    high: float
    log: bool = False

    def value(self, z):
        """Unconstrained z -> a value strictly within (low, high)."""
        lo, hi = (math.log(self.low), math.log(self.high)) if self.log else (self.low, self.high)
        v = lo + (hi - lo) * jax.nn.sigmoid(jnp.clip(z, -Z_MAX, Z_MAX))
        return jnp.exp(v) if self.log else v

    def place(self, value):
        """Where a value sits within the bounds: 0 at low, 1 at high (in log where searched so)."""
        lo, hi = (np.log(self.low), np.log(self.high)) if self.log else (self.low, self.high)
        return ((np.log(value) if self.log else value) - lo) / (hi - lo)

    def coordinate(self, value: float) -> float:
        """The inverse of value(): the z of a value inside the bounds."""
        u = float(self.place(value))
        return float(np.clip(math.log(u / (1.0 - u)), -Z_MAX, Z_MAX))


@dataclasses.dataclass(frozen=True)
class Score:
    held: float = 1.0
    within_bounds: float = 1.0
    error: float = 0.5
    error_cap: float = 4.0


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    name: str
    distribution: SweepSpec  # the episodes' distribution (its seed: the validation seed)
    distribution_file: str
    params: tuple[Param, ...]
    seed: int = 0
    iterations: int = 20
    pairs: int = 8
    episodes: int = 32
    sigma: float = 0.3
    learning_rate: float = 0.1
    validation_episodes: int = 512
    score: Score = Score()

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(p.key for p in self.params)

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("distribution",)}
        d["params"] = [dataclasses.asdict(p) for p in self.params]
        d["score"] = dataclasses.asdict(self.score)
        d["distribution_spec"] = self.distribution.as_dict()
        return json.loads(json.dumps(d))


def _number(d: dict, key: str, lo: float, default=None, integer=False, lo_open=False) -> Any:
    v = d.get(key, default)
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or (v <= lo if lo_open else v < lo):
        want = "an integer" if integer else "a number"
        raise ConfigError(f"{key}: expected {want} {'>' if lo_open else '>='} {lo}, got {v!r}")
    return v if integer else float(v)


def _param(i: int, d, defaults) -> Param:
    where = f"params[{i}]"
    if not isinstance(d, dict) or set(d) - {"key", "low", "high", "log"} or not isinstance(d.get("key"), str):
        raise ConfigError(f"{where}: expected {{key = \"section.field\", low, high, log}}")
    key = d["key"]
    section, _, field = key.partition(".")
    if section not in TUNABLE_SECTIONS or not is_traced(key):
        raise ConfigError(f"{where}: {key!r} is not a traced key of {', '.join(TUNABLE_SECTIONS)} (only those "
                          "are the controller's own and share one compiled program across candidates)")
    default = getattr(getattr(defaults, section), field)
    if isinstance(default, (bool, str, int)):
        raise ConfigError(f"{where} ({key}): an integer or choice cannot be tuned by a gradient; fix it in the "
                          "distribution's [base] or sweep it")
    lo, hi = d.get("low"), d.get("high")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
        raise ConfigError(f"{where} ({key}): expected numbers low < high, got {lo!r}, {hi!r}")
    log = d.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{where} ({key}): log must be true or false, got {log!r}")
    if log and lo <= 0:
        raise ConfigError(f"{where} ({key}): log needs low > 0")
    for v in (lo, hi):  # the config's own range for the key
        try:
            config_from_dict(merge_overrides({}, [f"{key}={json.dumps(float(v))}"]))
        except ConfigError as e:
            raise ConfigError(f"{where}: bound {v}: {e}") from None
    if not lo < default < hi:
        raise ConfigError(f"{where} ({key}): the default {default} must lie strictly between low and high")
    return Param(key, float(lo), float(hi), log)


def parse_tune(data: dict, here: Path, overrides=()) -> TuneSpec:
    """A tune file's table (`here`: its folder, for a relative distribution), with `overrides`:
    the file's own keys (`iterations=2`) set it, any other key (a config key, or the
    distribution's `chunk_size`) goes to the distribution."""
    own, other = [], []
    for o in overrides:
        (own if o.split("=", 1)[0].strip().split(".")[0] in SPEC_KEYS else other).append(o)
    data = merge_overrides(data, own)
    unknown = sorted(set(data) - SPEC_KEYS)
    if unknown:
        raise ConfigError(f"unknown tune key {unknown[0]}; allowed: {sorted(SPEC_KEYS)}")
    dist_file = data.get("distribution", str(BENCHMARK_FILE))
    if not isinstance(dist_file, str):
        raise ConfigError(f"distribution: expected the path of a sweep file, got {dist_file!r}")
    path = Path(dist_file) if Path(dist_file).is_absolute() else here / dist_file
    dist = load_sweep(path, [sweep_override(o) for o in other])
    if dist.grid or dist.random_axes:
        raise ConfigError(f"distribution {path}: a tune distribution has no [[grid]] or [random] axes (the "
                          "candidates are its points)")
    defaults = config_from_dict(dist.base)
    raw = data.get("params")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("params: expected at least one [[params]] table")
    params = tuple(_param(i, d, defaults) for i, d in enumerate(raw))
    keys = [p.key for p in params]
    drawn = {a.key for a in dist.randomize}
    if len(set(keys)) != len(keys):
        raise ConfigError(f"params: a key appears twice: {keys}")
    if drawn & set(keys):
        raise ConfigError(f"params: {sorted(drawn & set(keys))[0]} is drawn by the distribution's [randomize]")
    score = data.get("score", {})
    if not isinstance(score, dict) or set(score) - set(SCORE_KEYS):
        raise ConfigError(f"score: expected a table of {', '.join(SCORE_KEYS)}")
    sc = Score(**{k: _number(score, k, 0.0, getattr(Score(), k)) for k in SCORE_KEYS[:3]},
               error_cap=_number(score, "error_cap", 0.0, Score().error_cap, lo_open=True))
    name = data.get("name", "tune")
    seed = _number(data, "seed", 0, 0, integer=True)
    if seed == dist.seed:
        raise ConfigError(f"seed: {seed} is the distribution's validation seed; tune on another one")
    return TuneSpec(
        name=str(name), distribution=dist, distribution_file=str(path), params=params, seed=seed,
        iterations=_number(data, "iterations", 1, 20, integer=True), pairs=_number(data, "pairs", 1, 8, integer=True),
        episodes=_number(data, "episodes", 1, 32, integer=True), sigma=_number(data, "sigma", 0.0, 0.3, lo_open=True),
        learning_rate=_number(data, "learning_rate", 0.0, 0.1, lo_open=True),
        validation_episodes=_number(data, "validation_episodes", 0, 512, integer=True), score=sc)


def load_tune(path: str | Path, overrides=()) -> TuneSpec:
    return parse_tune(read_toml(path, "tune file"), Path(path).resolve().parent, overrides)


# ----------------------------------------------------------------- the ES step (pure)


class State(NamedTuple):
    """The checkpoint: iterations done, z, the optimiser's state, the history rows."""

    iteration: int
    z: jax.Array  # (D,) unconstrained coordinates
    opt_state: optax.OptState
    history: list


def optimiser(spec: TuneSpec) -> optax.GradientTransformation:
    return optax.adam(spec.learning_rate)


def default_values(spec: TuneSpec) -> np.ndarray:
    """The tuned keys' values in the distribution's base config (the defaults, where it is silent)."""
    cfg = config_from_dict(spec.distribution.base)
    return np.asarray([getattr(getattr(cfg, k.split(".")[0]), k.split(".")[1]) for k in spec.keys], np.float64)


def initial_state(spec: TuneSpec) -> State:
    z = jnp.asarray([p.coordinate(v) for p, v in zip(spec.params, default_values(spec))], jnp.float32)
    return State(0, z, optimiser(spec).init(z), [])


def values(spec: TuneSpec, z: jax.Array) -> np.ndarray:
    """(..., D) unconstrained -> (..., D) values within the bounds (float64 for the configs)."""
    return np.stack([np.asarray(p.value(z[..., i]), np.float64) for i, p in enumerate(spec.params)], axis=-1)


def perturbations(spec: TuneSpec, iteration: int) -> jax.Array:
    key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(spec.seed), SALT), iteration)
    return jax.random.normal(key, (spec.pairs, len(spec.params)), jnp.float32)


def candidates(spec: TuneSpec, z: jax.Array, eps: jax.Array) -> jax.Array:
    """(1 + 2 pairs, D): the centre, then z + sigma eps_j, then z - sigma eps_j."""
    return jnp.concatenate([z[None], z + spec.sigma * eps, z - spec.sigma * eps])


def centred_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-1/2, 1/2] (ties share their mean rank): the update sees the order of
    the candidates, not the scale of the score."""
    if len(x) < 2:
        return np.zeros(len(x))
    return (sps.rankdata(x) - 1.0) / (len(x) - 1.0) - 0.5


def ascent(spec: TuneSpec, eps: jax.Array, fitness: np.ndarray) -> jax.Array:
    """The ES estimate of the fitness' gradient in z from the 2 pairs perturbed fitnesses."""
    u = jnp.asarray(centred_ranks(np.asarray(fitness, np.float64)), jnp.float32)
    plus, minus = u[: spec.pairs], u[spec.pairs:]
    return ((plus - minus) @ eps) / (2.0 * spec.pairs * spec.sigma)


def es_step(spec: TuneSpec, state: State, eps: jax.Array, fitness: np.ndarray) -> tuple[State, jax.Array]:
    """One optimiser step from the candidates' fitness (centre first): adam minimises, so it
    is given the negated ascent direction."""
    g = ascent(spec, eps, np.asarray(fitness)[1:])
    updates, opt_state = optimiser(spec).update(-g, state.opt_state, state.z)
    return State(state.iteration + 1, optax.apply_updates(state.z, updates), opt_state, state.history), g


# ----------------------------------------------------------------- episodes and their score


def episode_score(episodes: pd.DataFrame, score: Score, position_bound_m: float,
                  orientation_bound_rad: float) -> pd.Series:
    """Per episode with a grasp (rows without one are left out: the tuned values cannot change
    them): held + within both bounds - the capped normalised pose errors."""
    flags = outcomes(episodes)
    ran = episodes[~flags["no_grasp"]]
    f = flags.loc[ran.index]
    cap = score.error_cap

    def norm(col, bound):
        e = ran[col].to_numpy(float) / bound
        return np.where(f["held"] & np.isfinite(e), np.minimum(e, cap) / cap, 1.0)

    err = 0.5 * (norm("position_error_max_m", position_bound_m) + norm("orientation_error_max_rad",
                                                                     orientation_bound_rad))
    s = (score.held * f["held"].astype(float) + score.within_bounds * f["within_bounds"].astype(float)
         - score.error * err)
    return pd.Series(s.to_numpy(float), index=ran.index)


def iteration_seed(spec: TuneSpec, iteration: int) -> int:
    """The sweep seed of one iteration's episodes: drawn from the tuning seed's key, never the
    validation seed (each iteration sees new objects, tasks and noise)."""
    key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(spec.seed), SALT + 1), iteration)
    s = int(jax.random.randint(key, (), 2, 2**31 - 1))
    return s + 1 if s == spec.distribution.seed else s


def candidate_sweep(spec: TuneSpec, name: str, xs: np.ndarray, seed: int, episodes: int) -> SweepSpec:
    """The candidates as the points of one sweep of the distribution (a zipped grid axis over
    the tuned keys): they share one program and every episode's draws."""
    rows = tuple(tuple(float(v) for v in x) for x in np.asarray(xs, np.float64))
    return dataclasses.replace(spec.distribution, name=name, grid=(GridAxis(spec.keys, rows),), random_axes=(),
                               samples=0, episodes_per_point=episodes, seed=seed)


def run_candidates(sweep_spec: SweepSpec, out: Path, score: Score, programs: dict | None, progress: bool,
                   after_chunk=None) -> tuple[pd.DataFrame, pd.Series]:
    """Run (or finish) the candidates' sweep into `out`; its episodes and their scores."""
    resume = out.is_dir() and (out / "manifest.json").is_file()
    if not (resume and (out / "episodes.parquet").is_file() and "finished" in store.read_manifest(out)):
        sweep.run_sweep(sweep_spec, out, resume=resume, progress=progress, after_chunk=after_chunk, programs=programs)
    episodes = pd.read_parquet(out / "episodes.parquet")
    ep = config_from_dict(sweep_spec.base).episode
    return episodes, episode_score(episodes, score, ep.position_bound_m, ep.orientation_bound_rad)


# ----------------------------------------------------------------- the run


def _save(out: Path, state: State) -> None:
    leaves, _ = jax.tree.flatten(state.opt_state)
    store.write_json(out / "state.json", {"iteration": state.iteration, "z": np.asarray(state.z).tolist(),
                                          "opt_state": [np.asarray(a).tolist() for a in leaves],
                                          "history": state.history})


def _load(out: Path, spec: TuneSpec) -> State:
    doc = json.loads((out / "state.json").read_text())
    fresh = initial_state(spec)
    leaves, treedef = jax.tree.flatten(fresh.opt_state)
    opt = jax.tree.unflatten(treedef, [jnp.asarray(v, a.dtype) for v, a in zip(doc["opt_state"], leaves)])
    return State(doc["iteration"], jnp.asarray(doc["z"], jnp.float32), opt, doc["history"])


def open_run(spec: TuneSpec, out: Path, resume: bool) -> State:
    """A new run folder, or the checkpoint of the same tune (refused for another one)."""
    out = Path(out)
    if store.prepare_dir(out, resume, spec.as_dict(), record="tune.json", what="tune", kind="tune run"):
        return _load(out, spec) if (out / "state.json").is_file() else initial_state(spec)
    out.mkdir(parents=True, exist_ok=True)
    store.write_json(out / "tune.json", {"spec": spec.as_dict()})
    store.write_json(out / "provenance.json", {**store.provenance(), "started": store.now()})
    return initial_state(spec)


Evaluate = Callable[[int, np.ndarray], tuple[np.ndarray, dict]]


def optimise(spec: TuneSpec, out: Path, evaluate: Evaluate, resume: bool = False, progress: bool = True,
             after_iteration=None) -> State:
    """The ES loop with a checkpoint after every iteration. `evaluate(i, xs)` gives each
    candidate's fitness (centre first) and a dict of the centre's figures for the history;
    `after_iteration(i)` is a test hook."""
    out = Path(out)
    state = open_run(spec, out, resume)
    bar = tqdm(total=spec.iterations, initial=state.iteration, unit="it", desc=spec.name, disable=not progress)
    while state.iteration < spec.iterations:
        t0 = time.perf_counter()
        i = state.iteration
        eps = perturbations(spec, i)
        xs = values(spec, candidates(spec, state.z, eps))
        fitness, info = evaluate(i, xs)
        centre = dict(zip(spec.keys, xs[0].tolist()))
        state, g = es_step(spec, state, eps, fitness)
        row = {"iteration": i, **info, "fitness_centre": float(fitness[0]),
               "fitness_perturbed_mean": float(np.mean(fitness[1:])),
               "fitness_perturbed_max": float(np.max(fitness[1:])),
               "ascent_norm": float(jnp.linalg.norm(g)), **centre, "wall_s": time.perf_counter() - t0}
        state = state._replace(history=[*state.history, row])
        _save(out, state)
        bar.update(1)
        bar.set_postfix(score=f"{fitness[0]:.3f}")
        if after_iteration is not None:
            after_iteration(i)
    bar.close()
    history = pd.DataFrame(state.history)
    store.write_atomic(out / "history.csv", lambda p: history.to_csv(p, index=False))
    return state


class _Used(dict):
    """A program cache that records which keys a run looked up or added."""

    def __init__(self, programs: dict):
        super().__init__(programs)
        self.used: set[str] = set()

    def get(self, key, default=None):
        self.used.add(key)
        return super().get(key, default)

    def __setitem__(self, key, value):
        self.used.add(key)
        super().__setitem__(key, value)


def keep_used(programs: dict | None, run: Callable[[dict | None], Any]) -> Any:
    """run(cache) with `programs`, which keeps afterwards only the programs that this run used.
    Each iteration draws new objects and static values, so most of its programs are its own:
    kept for good they pile up. Each holds about 1,600 memory mappings of the 65,530 Linux
    gives a process (runtime.MAX_KEPT bounds any cache), so what another iteration will not
    use goes at once."""
    if programs is None:
        return run(None)
    cache = _Used(programs)
    result = run(cache)
    programs.clear()
    programs.update({k: v for k, v in cache.items() if k in cache.used})
    return result


def episode_evaluator(spec: TuneSpec, out: Path, programs: dict | None = None, progress: bool = False,
                      after_chunk=None) -> Evaluate:
    """Fitness of each candidate: its mean episode score over the iteration's episodes;
    `programs` keeps the compiled programs the last iteration used."""
    def evaluate(i: int, xs: np.ndarray):
        sw = candidate_sweep(spec, f"{spec.name}-{i:04d}", xs, iteration_seed(spec, i), spec.episodes)
        episodes, s = keep_used(programs, lambda cache: run_candidates(
            sw, out / "iterations" / f"{i:04d}", spec.score, cache, progress, after_chunk))
        by_point = s.groupby(episodes.loc[s.index, "point"]).mean().reindex(range(len(xs)))
        if by_point.isna().any():
            raise ConfigError(f"iteration {i}: no episode of the distribution had a grasp (all {spec.episodes} "
                              "refused); raise `episodes`")
        flags = outcomes(episodes[episodes["point"] == 0])
        ran = flags[~flags["no_grasp"]]
        m, lo, hi = mean_interval(s[episodes.loc[s.index, "point"] == 0])
        info = {"sweep_seed": sw.seed, "episodes_with_grasp": int(len(ran)), "score_centre_ci_low": lo,
                "score_centre_ci_high": hi, "held_centre": float(ran["held"].mean()),
                "within_bounds_centre": float(ran["within_bounds"].mean())}
        return by_point.to_numpy(float), info

    return evaluate


def validate(spec: TuneSpec, out: Path, state: State, programs: dict | None = None, progress: bool = False) -> dict:
    """The defaults against the tuned values on the validation seed (the distribution file's),
    paired episode by episode; proposed.toml where the tuned values win."""
    defaults, tuned = default_values(spec), values(spec, state.z[None])[0]
    sw = candidate_sweep(spec, f"{spec.name}-validation", np.stack([defaults, tuned]), spec.distribution.seed,
                         spec.validation_episodes)
    episodes, s = run_candidates(sw, out / "validation", spec.score, programs, progress)
    flags = outcomes(episodes)
    table = {}
    for point, name in ((0, "defaults"), (1, "tuned")):
        rows = episodes.index[episodes["point"] == point]
        grasped = rows[~flags.loc[rows, "no_grasp"]]
        m, lo, hi = mean_interval(s.loc[grasped])
        table[name] = {"values": dict(zip(spec.keys, (defaults if point == 0 else tuned).tolist())),
                       **rates(flags.loc[rows]), "score": m, "score_ci": [lo, hi]}
    paired = pd.DataFrame({"point": episodes.loc[s.index, "point"], "episode": episodes.loc[s.index, "episode"],
                           "score": s}).pivot(index="episode", columns="point", values="score").dropna()
    diff, lo, hi = mean_interval(paired[1] - paired[0]) if len(paired) else (math.nan,) * 3
    wins = bool(np.isfinite(lo) and lo > 0)
    doc = {"validation_seed": spec.distribution.seed, "episodes": spec.validation_episodes, **table,
           "score_gain": diff, "score_gain_ci": [lo, hi], "tuned_wins": wins}
    store.write_json(out / "report.json", doc)
    if wins:
        lines = [f"# tuned by `mjx-regrasp tune` ({spec.name}): score {table['defaults']['score']:.4f} -> "
                 f"{table['tuned']['score']:.4f} on seed {spec.distribution.seed}, gain {diff:.4f} "
                 f"[{lo:.4f}, {hi:.4f}]; pass it with --config"]
        for section in dict.fromkeys(k.split(".")[0] for k in spec.keys):
            lines.append(f"[{section}]")
            lines += [f"{k.split('.')[1]} = {v!r}" for k, v in zip(spec.keys, tuned.tolist())
                      if k.startswith(section + ".")]
        store.write_atomic(out / "proposed.toml", lambda p: p.write_text("\n".join(lines) + "\n"))
    return doc
