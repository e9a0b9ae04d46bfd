"""Running a sweep (sweep_spec.py says what a sweep file is): chunk by chunk into a
resumable results store with per-point statistics.

Store (DIR): chunks/*.parquet (one per finished chunk, written atomically), manifest.json
(resolved spec, points, provenance, chunk plan, chunks done, times), and when all chunks
are done episodes.parquet, summary.parquet and summary.csv (stats.summarize per point).
`--resume` after any interruption, SIGKILL included, finishes with the same results.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pandas as pd
from tqdm import tqdm

from . import params as params_mod
from . import runtime, stats, store
from .episode import metrics
from .sweep_spec import (
    SweepSpec,
    group_variants,
    model_signature,
    plan_chunks,
    point_config,
    points,
    resolve_chunk_size,
)


def run_sweep(spec: SweepSpec, out: Path, resume: bool = False, progress: bool = True,
              after_chunk=None, programs: dict | None = None) -> Path:
    """Run (or resume) a sweep into `out`. `after_chunk(i)` is a test hook.

    `programs`: a dict the caller keeps between calls in one process (a notebook, a test
    module): a group whose program is unchanged (runtime.program_key: same non-traced
    config, model variants, chunk shape and devices) reuses its compiled program."""
    out = Path(out)
    pts = points(spec)
    cfgs = [point_config(spec, p) for p in pts]  # every point validated before anything is written
    manifest = store.prepare_dir(out, resume, spec.as_dict())
    n_dev = len(jax.devices())
    chunk_size = resolve_chunk_size(spec, manifest, jax.default_backend(), n_dev)
    group_points, chunks = plan_chunks(spec, pts, cfgs, chunk_size)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    started = store.now()
    manifest = manifest or {
        "spec": json.loads(json.dumps(spec.as_dict())), "points": pts, **store.provenance(), "started": started,
        "chunks_total": len(chunks), "chunks_done": [], "chunk_size_resolved": chunk_size,
        "compile_groups": len(group_points),
    }
    manifest.setdefault("resumed", [])
    if resume:
        manifest["resumed"].append(started)
    done = {c.name for c in chunks if (out / "chunks" / c.name).is_file()}
    manifest["chunks_done"] = sorted(done)
    store.write_json(out / "manifest.json", manifest)
    axis_keys = list(pts[0].keys()) if pts else []
    todo = [c for c in chunks if c.name not in done]
    total = sum(len(c.episodes) for c in chunks)
    bar = tqdm(total=total, initial=total - sum(len(c.episodes) for c in todo), unit="ep", disable=not progress,
               desc=spec.name)
    # one shape for every chunk (one compile per group), no larger than the longest chunk
    # needs, and the same number of episodes on every device
    padded = runtime.padded_size(max((len(c.episodes) for c in chunks), default=1), n_dev)
    point_params = params_mod.stack([params_mod.from_config(c) for c in cfgs])  # leading axis: points
    signatures = [model_signature(p) for p in pts]
    group_progs: dict[int, tuple[runtime.Program, dict]] = {}
    for n_chunk, chunk in enumerate(todo):
        g = chunk.group
        if g not in group_progs:
            variants, rows = group_variants(pts, cfgs, group_points[g])
            group_progs[g] = (runtime.program(variants, padded, False, programs), rows)
        prog, rows = group_progs[g]
        pairs = list(chunk.episodes)
        point_ids = np.array([p for p, _ in pairs])
        acc, _ = runtime.execute(prog, [e for _, e in pairs], jax.tree.map(lambda a, i=point_ids: a[i], point_params),
                                 [rows[signatures[p]] for p, _ in pairs])
        if jax.process_index() != 0:  # only the first process writes the store
            bar.update(len(pairs))
            continue
        m = metrics(acc, prog.cfg)
        df = pd.DataFrame({"point": point_ids, "episode": [e for _, e in pairs], "seed": spec.seed})
        for k in axis_keys:
            df[k] = [pts[p][k] for p, _ in pairs]
        for k, v in m.items():
            df[k] = np.asarray(v)
        store.write_atomic(out / "chunks" / chunk.name, lambda p, df=df: df.to_parquet(p, index=False))
        manifest["chunks_done"] = sorted(set(manifest["chunks_done"]) | {chunk.name})
        store.write_json(out / "manifest.json", manifest)
        bar.update(len(pairs))
        if after_chunk is not None:
            after_chunk(n_chunk)
    bar.close()
    if jax.process_index() == 0:
        finalize(out, axis_keys)
        manifest["finished"] = store.now()
        store.write_json(out / "manifest.json", manifest)
    return out


def finalize(out: Path, axis_keys: list[str]) -> None:
    files = sorted((out / "chunks").glob("*.parquet"))
    episodes = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    episodes = episodes.sort_values(["point", "episode"]).reset_index(drop=True)
    if episodes.duplicated(["point", "episode"]).any():
        raise RuntimeError(f"{out}: duplicated episodes in the chunk files")
    store.write_atomic(out / "episodes.parquet", lambda p: episodes.to_parquet(p, index=False))
    summary = stats.summarize(episodes, by=["point"], carry=axis_keys)
    store.write_atomic(out / "summary.parquet", lambda p: summary.to_parquet(p, index=False))
    store.write_atomic(out / "summary.csv", lambda p: summary.to_csv(p, index=False))
