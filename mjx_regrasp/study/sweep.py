"""Running a sweep (sweep_spec.py says what a sweep file is): chunk by chunk into a
resumable results store with per-point statistics.

Store (DIR): chunks/*.parquet (one per finished chunk, written atomically), manifest.json
(resolved spec, points, provenance, chunk plan, chunks done, times), and when all chunks
are done episodes.parquet, summary.parquet and summary.csv (stats.summarize per point),
and with [randomize] summary_randomized.csv (per point, success in quantile bins of each
drawn value).
`--resume` after any interruption, SIGKILL included, finishes with the same results.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import jax
import numpy as np
import pandas as pd
from jax.experimental import multihost_utils
from tqdm import tqdm

from mjx_regrasp.backends import runtime
from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import limits, stats, store
from mjx_regrasp.study.sweep_spec import (
    SweepSpec,
    distinct_variants,
    model_signature,
    n_points,
    plan_chunks,
    point_config,
    points,
    resolve_chunk_size,
)
from mjx_regrasp.world import objects, randomize, scene
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world.episode import metrics
from mjx_regrasp.world.grasp_synthesis import GraspError


def _plan_on_process_0(spec: SweepSpec, out: Path, resume: bool, pts, cfgs, no_grasp: dict,
                       skip_pairs=frozenset(), ep_cfgs=None) -> tuple[dict, int, list[bool]]:
    """Process 0 alone reads and prepares the store; every process gets the same plan
    (chunk size, which chunks are done). A refusal on process 0 stops every process."""
    leader, multi = jax.process_index() == 0, jax.process_count() > 1
    manifest, error, chunk_size, done = {}, None, 0, []
    if leader:
        try:
            manifest = store.prepare_dir(out, resume, spec.as_dict())
            backend, n_dev = jax.default_backend(), jax.local_device_count() * jax.process_count()
            chunk_size = resolve_chunk_size(spec, manifest, backend, n_dev)
            _, chunks = plan_chunks(spec, pts, cfgs, chunk_size, skip=set(no_grasp), skip_pairs=skip_pairs,
                                    episode_cfgs=ep_cfgs)
            # a chunk counts as done only if it is the file the manifest recorded (checksum,
            # rows, columns): a truncated or foreign one is computed again
            records = manifest.get("chunk_records", {})
            done = [store.chunk_is_intact(out / "chunks" / c.name, records.get(c.name), len(c.episodes))
                    for c in chunks]
        except ConfigError as e:
            error = e
    if multi:
        head = multihost_utils.broadcast_one_to_all(np.array([error is not None, chunk_size, len(done)]))
        if head[0]:
            if leader:
                raise error
            raise ConfigError(f"process 0 refused the store {out} (its message says why)")
        chunk_size, n = int(head[1]), int(head[2])
        flags = np.array(done if leader else [False] * n, dtype=np.int32)
        done = [bool(x) for x in multihost_utils.broadcast_one_to_all(flags)] if n else []
    elif error is not None:
        raise error
    return manifest, chunk_size, done


def _gather_parts(tree, n: int, part: int):
    """Every process's `part` rows (the first `n` real, the rest padding) into n rows on all."""
    gathered = multihost_utils.process_allgather(tree)  # (processes, part, ...)
    return jax.tree.map(lambda a: np.asarray(a).reshape(-1, *a.shape[2:])[:n], gathered)


def _episode_rows(spec: SweepSpec, pts, cfgs, axis_keys, pairs, episode_cfgs=None, **columns) -> pd.DataFrame:
    """The identifying columns of (point, episode) rows: point, episode, seed, the object's
    size across (the episode's own with a drawn object.scale), the point's axis values; then
    `columns`."""
    obj = [(cfgs[p] if episode_cfgs is None else episode_cfgs[(p, e)]).object for p, e in pairs]
    df = pd.DataFrame({"point": [p for p, _ in pairs], "episode": [e for _, e in pairs], "seed": spec.seed,
                       "object_extent_m": [objects.extent_m(o) for o in obj], **columns})
    for k in axis_keys:
        df[k] = [pts[p][k] for p, _ in pairs]
    return df


def episode_configs(spec: SweepSpec, cfgs: list) -> dict[tuple[int, int], object] | None:
    """With drawn config values ([randomize] keys other than the model-field edits) every
    episode has its own config, by (point, episode): its point's with the values drawn from the
    episode's key (randomize.draw, the same values its row stores). None without any."""
    if not randomize.config_axes(spec.randomize):
        return None
    drawn = randomize.draw(spec.randomize, spec.seed, range(spec.episodes_per_point))
    return {(p, e): randomize.episode_config(cfg, spec.randomize, drawn[e], f"point {p}, episode {e}")
            for p, cfg in enumerate(cfgs) for e in range(spec.episodes_per_point)}


def episode_grasp_errors(episode_cfgs: dict | None, skip_points, progress: bool = False) -> dict[tuple[int, int], str]:
    """Episodes whose drawn object has no grasp (their point's nominal object may have one);
    each distinct object is synthesised once, with a progress bar where there are many."""
    by_model: dict[str, list] = {}
    for (p, e), cfg in (episode_cfgs or {}).items():
        if p not in skip_points:
            by_model.setdefault(randomize.model_key(cfg), []).append(((p, e), cfg))
    out = {}
    for pairs in tqdm(by_model.values(), unit="grasp", desc="grasp synthesis",
                      disable=not progress or len(by_model) < 8,
                      leave=False):
        try:
            scene.grasp_for(pairs[0][1])
        except GraspError as err:
            out.update({pe: str(err) for pe, _ in pairs})
    return out


def _with_draws(df: pd.DataFrame, spec: SweepSpec, drawn: np.ndarray) -> pd.DataFrame:
    """The rows with their episodes' drawn values (`drawn` (rows, axes), randomize.draw)."""
    for col, v in zip(randomize.columns(spec.randomize), drawn.T):
        df[col] = list(v)  # floats, ints or choices: pandas gives each column its type
    return df


def grasp_errors(cfgs: list) -> dict[int, str]:
    """Points whose object has no grasp (grasp synthesis' message), checked before anything
    runs: such a point is counted (no_grasp), not allowed to stop the sweep."""
    out = {}
    for i, cfg in enumerate(cfgs):
        try:
            scene.grasp_for(cfg)
        except GraspError as e:
            out[i] = str(e)
    return out


def run_sweep(spec: SweepSpec, out: Path, resume: bool = False, progress: bool = True,
              after_chunk=None, programs: dict | None = None) -> Path:
    """Run (or resume) a sweep into `out`, holding the store's lock (process 0) throughout:
    a second writer is refused, naming the holder. A plan too large for this machine is
    refused before anything is written."""
    limits.check_plan(n_points(spec) * spec.episodes_per_point)
    with store.locked(out) if jax.process_index() == 0 else contextlib.nullcontext():
        return _run_sweep(spec, Path(out), resume, progress, after_chunk, programs)


def _run_sweep(spec: SweepSpec, out: Path, resume: bool, progress: bool, after_chunk, programs) -> Path:
    """Run (or resume) a sweep into `out`. `after_chunk(i)` is a test hook.

    `programs`: a dict the caller keeps between calls in one process (a notebook, a test
    module): a group whose program is unchanged (runtime.program_key: same non-traced
    config, model variants, chunk shape and devices) reuses its compiled program.

    Several processes (jax.distributed initialised, e.g. `--coordinator`): process 0 alone
    prepares and writes the store; each chunk's episodes are split over the processes, each
    computes its part on its own devices, and the parts are gathered to process 0."""
    out = Path(out)
    leader, n_proc, rank = jax.process_index() == 0, jax.process_count(), jax.process_index()
    pts = points(spec)
    cfgs = [point_config(spec, p) for p in pts]  # every point validated before anything is written
    if spec.randomize and any(c.sim.impl == "warp" for c in cfgs):
        raise ConfigError("[randomize] draws model fields per episode: it needs sim.impl 'jax' or 'mujoco', not 'warp'")
    ep_cfgs = episode_configs(spec, cfgs)  # drawn sizes: every episode its own object (or None)
    no_grasp = grasp_errors(cfgs)
    no_grasp_eps = episode_grasp_errors(ep_cfgs, set(no_grasp), progress and leader)
    manifest, chunk_size, done_flags = _plan_on_process_0(spec, out, resume, pts, cfgs, no_grasp, set(no_grasp_eps),
                                                          ep_cfgs)
    group_points, chunks = plan_chunks(spec, pts, cfgs, chunk_size, skip=set(no_grasp), skip_pairs=set(no_grasp_eps),
                                       episode_cfgs=ep_cfgs)
    done = {c.name for c, d in zip(chunks, done_flags) if d}
    started = store.now()
    if leader:
        (out / "chunks").mkdir(parents=True, exist_ok=True)
        manifest = manifest or {
            "spec": json.loads(json.dumps(spec.as_dict())), "points": pts, **store.provenance(),
            "processes": n_proc, "started": started, "chunks_total": len(chunks), "chunks_done": [],
            "chunk_size_resolved": chunk_size, "compile_groups": len(group_points),
            "sim_impl": sorted({c.sim.impl for c in cfgs}),  # the backends that ran (auto resolved)
            "no_grasp": {str(i): msg for i, msg in no_grasp.items()},
            "no_grasp_episodes": {f"{p}:{e}": msg for (p, e), msg in no_grasp_eps.items()},  # drawn sizes
        }
        manifest.setdefault("resumed", [])
        if resume:
            manifest["resumed"].append(started)
        manifest["chunks_done"] = sorted(done)
        manifest["chunk_records"] = {k: v for k, v in manifest.get("chunk_records", {}).items() if k in done}
        store.write_json(out / "manifest.json", manifest)
    axis_keys = list(pts[0].keys()) if pts else []
    if leader:
        for i, msg in no_grasp.items():  # counted as failures: one row per episode, nothing ran
            df = _episode_rows(spec, pts, cfgs, axis_keys, [(i, e) for e in range(spec.episodes_per_point)],
                               dropped=False, diverged=False, no_grasp=True, meets_bounds=False, grasp_error=msg)
            store.write_atomic(out / "chunks" / f"nograsp_p{i:05d}.parquet",
                               lambda p, df=df: df.to_parquet(p, index=False))
        for i in sorted({p for p, _ in no_grasp_eps}):  # drawn sizes without a grasp, with their draws
            pairs = [pe for pe in no_grasp_eps if pe[0] == i]
            df = _episode_rows(spec, pts, cfgs, axis_keys, pairs, ep_cfgs, dropped=False, diverged=False,
                               no_grasp=True, meets_bounds=False, grasp_error=[no_grasp_eps[pe] for pe in pairs])
            df = _with_draws(df, spec, randomize.draw(spec.randomize, spec.seed, [e for _, e in pairs]))
            store.write_atomic(out / "chunks" / f"nograsp_p{i:05d}_drawn.parquet",
                               lambda p, df=df: df.to_parquet(p, index=False))
    todo = [c for c in chunks if c.name not in done]
    total = sum(len(c.episodes) for c in chunks)
    bar = tqdm(total=total, initial=total - sum(len(c.episodes) for c in todo), unit="ep",
               disable=not (progress and leader), desc=spec.name)
    # one shape for every chunk (one compile per group): each process's part of the longest
    # chunk, the same number of episodes on each of its devices
    part = -(-max((len(c.episodes) for c in chunks), default=1) // n_proc)
    padded = runtime.padded_size(part)
    point_params = params_mod.stack([params_mod.from_config(c) for c in cfgs])  # leading axis: points
    signatures = [model_signature(p) for p in pts]

    def variant_key(p: int, e: int):  # a model variant per point's object, or per drawn object
        return signatures[p] if ep_cfgs is None else (signatures[p], randomize.model_key(ep_cfgs[(p, e)]))

    def variant_cfg(p: int, e: int):
        return cfgs[p] if ep_cfgs is None else ep_cfgs[(p, e)]

    model_axes = randomize.model_axes(spec.randomize)  # drawn model fields (other draws: own configs)
    model_cols = [i for i, a in enumerate(spec.randomize) if a in model_axes]
    # a group's program lives while its chunks run, no longer: a sweep of many groups (drawn
    # static values) would otherwise hold every compiled program to the end and run the process
    # out of memory mappings (runtime.MAX_KEPT says why)
    last_todo = {c.group: i for i, c in enumerate(todo)}
    group_progs: dict[int, tuple[runtime.Backend, dict]] = {}
    for n_chunk, chunk in enumerate(todo):
        g = chunk.group
        if g not in group_progs:
            variants, rows = distinct_variants((variant_key(p, e), variant_cfg(p, e))
                                               for c in chunks if c.group == g for p, e in c.episodes)
            limits.check_batch(padded, variants[0], with_log=False, what="chunk_size (episodes per call)")
            group_progs[g] = (runtime.program(variants, padded, False, programs, randomized=model_axes), rows)
        prog, rows = group_progs[g]
        pairs = list(chunk.episodes)
        # this process's share of the chunk; a process with no real rows pads with the last one
        share = list(range(rank * part, min((rank + 1) * part, len(pairs)))) or [len(pairs) - 1]
        mine = [pairs[i] for i in share]
        point_ids = np.array([p for p, _ in mine])
        # each episode's drawn values (from its key alone), drawn once for the whole chunk
        drawn = randomize.draw(spec.randomize, spec.seed, [e for _, e in pairs]) if spec.randomize else None
        # traced values: the point's, or each episode's own where they were drawn
        rows_params = (jax.tree.map(lambda a, i=point_ids: a[i], point_params) if ep_cfgs is None
                       else params_mod.stack([params_mod.from_config(ep_cfgs[pe]) for pe in mine]))
        acc, _ = runtime.execute(prog, [e for _, e in mine], rows_params, [rows[variant_key(p, e)] for p, e in mine],
                                 randomized=None if not model_axes else randomize.numeric(drawn[share], model_cols))
        if n_proc > 1:
            acc = jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[-1:], part - len(a), 0)]), acc)
            acc = _gather_parts(acc, len(pairs), part)
        run_cfg = prog.cfg
        if last_todo[g] == n_chunk:
            del group_progs[g], prog
        if not leader:  # only the first process writes the store
            continue
        m = metrics(acc, run_cfg)
        df = _episode_rows(spec, pts, cfgs, axis_keys, pairs, ep_cfgs, no_grasp=False)
        if spec.randomize:  # each episode's drawn values, with its row
            df = _with_draws(df, spec, drawn)
        df = pd.concat([df, pd.DataFrame({k: np.asarray(v) for k, v in m.items()}, index=df.index)], axis=1)
        store.write_atomic(out / "chunks" / chunk.name, lambda p, df=df: df.to_parquet(p, index=False))
        manifest["chunk_records"][chunk.name] = store.chunk_record(out / "chunks" / chunk.name, len(df),
                                                                  list(df.columns))
        manifest["chunks_done"] = sorted(set(manifest["chunks_done"]) | {chunk.name})
        store.write_json(out / "manifest.json", manifest)
        bar.update(len(pairs))
        if after_chunk is not None:
            after_chunk(n_chunk)
    bar.close()
    if leader:
        finalize(out, axis_keys, len(pts), spec.episodes_per_point)
        manifest["finished"] = store.now()
        store.write_json(out / "manifest.json", manifest)
    if n_proc > 1:
        multihost_utils.sync_global_devices("mjx_regrasp.sweep finished")
    return out


def finalize(out: Path, axis_keys: list[str], n_points: int, episodes_per_point: int) -> None:
    """The episodes table and the summaries, once every (point, episode) is there exactly
    once: a store that holds any other set publishes no summary."""
    files = sorted((out / "chunks").glob("*.parquet"))
    episodes = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    episodes = episodes.sort_values(["point", "episode"]).reset_index(drop=True)
    have = list(zip(episodes["point"], episodes["episode"]))
    want = {(p, e) for p in range(n_points) for e in range(episodes_per_point)}
    if len(have) != len(want) or set(have) != want:
        missing = sorted(want - set(have))
        raise ConfigError(f"{out}: the chunk files hold {len(have)} episode rows ({len(set(have))} distinct), the "
                          f"sweep has {len(want)}" + (f"; missing e.g. point {missing[0][0]}, episode "
                                                      f"{missing[0][1]}" if missing else "")
                          + "; no summary written (--resume computes what is missing)")
    store.write_atomic(out / "episodes.parquet", lambda p: episodes.to_parquet(p, index=False))
    # the object's size labels its point, unless it was drawn per episode: then it is summarised
    drawn_size = episodes.groupby("point")["object_extent_m"].nunique().max() > 1
    summary = stats.summarize(episodes, by=["point"], carry=[*axis_keys] + ([] if drawn_size else ["object_extent_m"]))
    store.write_atomic(out / "summary.parquet", lambda p: summary.to_parquet(p, index=False))
    store.write_atomic(out / "summary.csv", lambda p: summary.to_csv(p, index=False))
    drawn = [c for c in episodes.columns if c.startswith(stats.RANDOMIZED_PREFIX)]
    if drawn:
        binned = stats.summarize_randomized(episodes, drawn, carry=axis_keys)
        store.write_atomic(out / "summary_randomized.csv", lambda p: binned.to_csv(p, index=False))
