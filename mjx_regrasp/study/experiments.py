"""Batches of episodes from Python, Jupyter and the CLI: `run_batch`, metrics.json, the
paper's figures (`reproduce fig5|fig6|fig7`) and traces of chosen sweep episodes.

    metrics.json = {"episodes": [{metric: value, ...}, ...], "mean": {...}, "counts": {...},
                    "summary": {... with 95 % intervals ...}, "config": {...}, "wall_s": ...,
                    provenance (git_commit, device, versions)}

Error means are taken over episodes that neither dropped nor diverged (stats.summarize);
those are counted, never averaged in.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_regrasp.backends import runtime
from mjx_regrasp.config import Config, ConfigError, config_from_dict, to_dict
from mjx_regrasp.study import figures, limits, stats, store, sweep
from mjx_regrasp.study.sweep_spec import parse_sweep, point_config
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import randomize, render
from mjx_regrasp.world.episode import metrics
from mjx_regrasp.world.scene import resolve_impl

FLAG_METRICS = stats.FLAGS


def with_overrides(cfg: Config, **sections) -> Config:
    d = to_dict(cfg)
    for sec, values in sections.items():
        d[sec].update(values)
    return config_from_dict(d)


def run_batch(cfg: Config, batch: int | None = None, episodes=None, programs: dict | None = None):
    """Run `batch` episodes (indices 0..batch-1, or the given `episodes`) on cfg.sim.impl;
    returns (metrics, log, wall_s). metrics: name -> (B,); log: field -> (B, T, ...).

    Gains, Algorithm 1 settings and noise (config.py's traced fields) enter the compiled
    program as arrays. `programs`: a dict kept between calls (a notebook session): a call
    that differs from an earlier one only in traced values and has the same batch size
    reuses its compiled program instead of compiling again.
    """
    cfg = resolve_impl(cfg)
    idx = np.arange(cfg.episode.batch if batch is None else batch) if episodes is None else np.asarray(episodes)
    limits.check_batch(len(idx), cfg, with_log=True, what="episode.batch")
    prog = runtime.program([cfg], runtime.padded_size(len(idx)), True, programs)
    t0 = time.perf_counter()
    acc, log = runtime.execute(prog, idx, params_mod.broadcast(params_mod.from_config(cfg), len(idx)), [0] * len(idx))
    wall = time.perf_counter() - t0
    return metrics(acc, cfg), {k: np.asarray(v) for k, v in log._asdict().items()}, wall


def episode_table(m: dict[str, np.ndarray], extra: dict | None = None) -> pd.DataFrame:
    df = pd.DataFrame({"episode": np.arange(len(m["dropped"])), **{k: np.asarray(v) for k, v in m.items()}})
    for k, v in (extra or {}).items():
        df[k] = list(v)
    return df


def summarize(m: dict[str, np.ndarray]) -> tuple[dict, dict, dict]:
    """(mean, counts, summary) of a batch: stats.summarize's one row; `mean` holds the
    flags as fractions of all episodes and every other metric over held episodes."""
    row = stats.summarize(episode_table(m)).iloc[0].to_dict()
    counts = {"episodes": int(row["n"]), "dropped": int(row["dropped"]), "diverged": int(row["diverged"]),
              "held": int(row["held"])}
    n = max(counts["episodes"], 1)
    mean = {"dropped": counts["dropped"] / n, "diverged": counts["diverged"] / n, "meets_bounds": row["success_rate"]}
    mean |= {k: float(row[f"{k}_mean"]) for k in m if k not in FLAG_METRICS}
    return mean, counts, {k: (v.item() if isinstance(v, np.generic) else v) for k, v in row.items()}


def _plain(x):
    x = np.asarray(x)
    return bool(x) if x.dtype == bool else (int(x) if np.issubdtype(x.dtype, np.integer) else
                                            (float(x) if np.issubdtype(x.dtype, np.number) else x.item()))


def metrics_document(cfg: Config, m: dict, wall_s: float, extra_episode: dict | None = None) -> dict:
    df = episode_table(m, extra_episode)
    eps = [{k: _plain(v) for k, v in row.items()} for row in df.to_dict("records")]
    mean, counts, summary = summarize(m)
    return {"episodes": eps, "mean": mean, "counts": counts, "summary": summary, "config": to_dict(cfg),
            "wall_s": wall_s, **store.provenance()}


# ----------------------------------------------------------------- commands

REPRODUCE_DEFAULTS = {
    # the paper's figures on the paper's gait (R, M, F, T without RETURN: config.schema.GAIT_PRESETS)
    "fig5": {"episode": {"batch": 64, "log_every": 1}, "gait": {"preset": "paper"}},
    # fig6 studies the exploration alone (the paper's Fig. 6): a faster slide (eta 2e-4) shows
    # the trend within N_max; over whole gait cycles that eta costs bounds (docs/results.md)
    "fig6": {"episode": {"batch": 16, "log_every": 1}, "gait": {"preset": "paper", "max_visits": 1},
             "explore": {"eta": 2e-4}},
    "fig7": {"episode": {"batch": 8, "log_every": 2}, "gait": {"preset": "paper"}},
}


FIGURES = ("fig5", "fig6", "fig7")
SWEEPS_DIR = Path(__file__).resolve().parents[2] / "sweeps"
NOT_REPRODUCED = ("smoke", "tune")  # the README's main job; a tune file (`mjx-regrasp tune`), not a sweep


def reproduce_plan(only=None) -> list[tuple[str, Path | None]]:
    """(name, sweep file or None for a figure) of every result `reproduce all` makes: the
    paper's figures, then every shipped sweep file but the smoke test; `only` picks some."""
    if not SWEEPS_DIR.is_dir():
        raise ConfigError(f"reproduce all: needs the source tree's sweeps/ ({SWEEPS_DIR} does not exist)")
    plan = [(f, None) for f in FIGURES] + [(p.stem, p) for p in sorted(SWEEPS_DIR.glob("*.toml"))
                                         if p.stem not in NOT_REPRODUCED]
    if only:
        names = [n for n, _ in plan]
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ConfigError(f"reproduce all --only: unknown {unknown}; choose from {names}")
        plan = [item for item in plan if item[0] in only]
    return plan


def run_episodes(cfg: Config, out: Path) -> dict:
    m, log, wall = run_batch(cfg)
    doc = metrics_document(cfg, m, wall)
    store.write_json(out / "metrics.json", doc)
    if cfg.episode.log_qpos:  # for `mjx-regrasp replay`
        render.save_log(out / render.LOG_FILE, log)
    figures.fig5(log, cfg, out / "trace_fig5_style.png", m)
    figures.fig7(log, cfg, out / "trace_fig7_style.png")
    return doc


def reproduce(name: str, cfg: Config, out: Path) -> dict:
    if name == "fig5":
        m, log, wall = run_batch(cfg)
        pe, oe = figures.fig5(log, cfg, out / "fig5.png", m)
        within = (pe < cfg.episode.position_bound_m) & (oe < cfg.episode.orientation_bound_rad) & ~m["dropped"]
        doc = metrics_document(cfg, m, wall, {"fig5_position_error_max_m": pe, "fig5_orientation_error_max_rad": oe,
                                              "fig5_within_bounds": within})
        doc["fig5_fraction_within_bounds"] = float(within.mean())
    elif name == "fig6":
        logs, docs, programs = {}, [], {}
        for objective in ("manipulability", "superposition"):  # traced: one compile for both
            c = with_overrides(cfg, explore={"objective": objective})
            m, log, wall = run_batch(c, programs=programs)
            logs[objective] = log
            docs.append((c, m, wall, objective))
        figures.fig6(logs, cfg, out / "fig6.png")
        merged = {k: np.concatenate([d[1][k] for d in docs]) for k in docs[0][1]}
        labels = np.array([d[3] for d in docs for _ in range(len(d[1]["dropped"]))], dtype=object)
        doc = metrics_document(cfg, merged, sum(d[2] for d in docs), {"objective": labels})
        doc["mean_by_objective"] = {d[3]: summarize(d[1])[0] for d in docs}
    elif name == "fig7":
        m, log, wall = run_batch(cfg)
        figures.fig7(log, cfg, out / "fig7.png")
        doc = metrics_document(cfg, m, wall)
    else:
        raise ValueError(f"unknown figure {name!r}; choose fig5, fig6 or fig7")
    store.write_json(out / "metrics.json", doc)
    return doc


def store_spec(store_dir: Path):
    """A sweep store's manifest and the sweep spec it ran."""
    manifest = store.read_manifest(store_dir)
    spec_doc = dict(manifest["spec"])
    if not spec_doc["random"]["axes"]:
        spec_doc.pop("random")
    return manifest, parse_sweep(spec_doc)


def store_episode_configs(store_dir: Path) -> dict[tuple[int, int], object] | None:
    """Every episode's own config of a store whose sweep draws them ([randomize]), by (point,
    episode), as the sweep drew them (sweep.episode_configs); None where it draws none."""
    manifest, spec = store_spec(Path(store_dir))
    return sweep.episode_configs(spec, [point_config(spec, p) for p in manifest["points"]])


def check_store_episodes(store_dir: Path, picks: list[tuple[int, int]]) -> None:
    """Every (point, episode) pick is one the store holds (a ConfigError before anything runs
    or is drawn)."""
    manifest, spec = store_spec(Path(store_dir))
    n_points = len(manifest["points"])
    for p, e in picks:
        if not 0 <= p < n_points:
            raise ConfigError(f"point {p}: the store {store_dir} has points 0..{n_points - 1}")
        if not 0 <= e < spec.episodes_per_point:
            raise ConfigError(f"episode {e}: the store {store_dir} has episodes 0..{spec.episodes_per_point - 1} "
                              "a point")
        why = manifest.get("no_grasp", {}).get(str(p)) or manifest.get("no_grasp_episodes", {}).get(f"{p}:{e}")
        if why:
            raise ConfigError(f"point {p}, episode {e}: no grasp exists for its object, so nothing ran ({why})")


def store_episode(store_dir: Path, point: int, episode: int, overrides=(), programs: dict | None = None):
    """One episode of a sweep store again, as the sweep ran it: the point's config (with
    `overrides`, e.g. episode.log_qpos=true), the sweep's seed and the episode's index, its
    drawn values (object, task, sensing). Returns (its config, metrics, log). On C MuJoCo
    (its controller in fixed blocks) the values are the store's exactly."""
    store_dir = Path(store_dir)
    check_store_episodes(store_dir, [(point, episode)])
    manifest, spec = store_spec(store_dir)
    cfg = point_config(spec, manifest["points"][point])
    if overrides:
        cfg = resolve_impl(config_from_dict(to_dict(cfg), overrides))
    drawn = randomize.draw(spec.randomize, spec.seed, [episode])
    if randomize.config_axes(spec.randomize):  # the episode's own config (drawn object, task, sensing)
        cfg = randomize.episode_config(cfg, spec.randomize, drawn[0], f"point {point}, episode {episode}")
    model_axes = randomize.model_axes(spec.randomize)
    cols = [i for i, a in enumerate(spec.randomize) if a in model_axes]
    prog = runtime.program([cfg], runtime.padded_size(1), True, programs, randomized=model_axes)
    p = params_mod.broadcast(params_mod.from_config(cfg), 1)
    score, log = runtime.execute(prog, [episode], p, [0],
                                 randomized=None if not model_axes else randomize.numeric(drawn, cols))
    return cfg, metrics(score, prog.cfg), {k: np.asarray(v) for k, v in log._asdict().items()}


def rerun_store_episode(store_dir: Path, point: int, episode: int, out: Path, overrides=()) -> dict:
    """`mjx-regrasp episode --from-store`: metrics.json (with `matches_store`: True, or the
    metrics whose value differs from the store's row), traces, and with log_qpos the log."""
    t0 = time.perf_counter()
    cfg, m, log = store_episode(store_dir, point, episode, overrides)
    row = pd.read_parquet(Path(store_dir) / "episodes.parquet")
    row = row[(row["point"] == point) & (row["episode"] == episode)].iloc[0]
    differ = [k for k, v in m.items() if k in row and not np.array_equal(np.asarray(v)[0], row[k], equal_nan=True)]
    doc = metrics_document(cfg, m, time.perf_counter() - t0)
    doc |= {"store": str(store_dir), "point": point, "episode": episode, "matches_store": differ or True}
    store.write_json(out / "metrics.json", doc)
    if cfg.episode.log_qpos:
        render.save_log(out / render.LOG_FILE, log)
    figures.fig5(log, cfg, out / "trace_fig5_style.png", m)
    figures.fig7(log, cfg, out / "trace_fig7_style.png")
    return doc


def trace_sweep_episodes(store_dir: Path, picks: list[tuple[int, int]], out: Path | None = None) -> list[Path]:
    """Re-run chosen (point, episode) pairs of a sweep store exactly (`store_episode`) and
    draw Fig. 5/7-style traces."""
    store_dir = Path(store_dir)
    check_store_episodes(store_dir, picks)
    out = store_dir / "plots" if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written, programs = [], {}
    for p, e in picks:
        cfg, m, log = store_episode(store_dir, p, e, programs=programs)
        path5, path7 = out / f"trace_p{p}_e{e}_fig5.png", out / f"trace_p{p}_e{e}_fig7.png"
        figures.fig5(log, cfg, path5, m)
        figures.fig7(log, cfg, path7)
        written += [path5, path7]
    return written
