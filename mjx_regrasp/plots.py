"""`mjx-regrasp plot DIR`: every metric against every swept axis with 95 % interval bands,
and Fig. 5/7-style traces of chosen episodes (re-simulated: keys are (seed, episode))."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

METRICS = ("success_rate", "drop_rate", "position_error_max_m", "orientation_error_max_rad", "rotation_achieved_rad",
           "force_error_rms_n", "regrasps_completed")


def plot_sweep(store: Path, out: Path | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    store = Path(store)
    out = store / "plots" if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = pd.read_parquet(store / "summary.parquet")
    manifest = json.loads((store / "manifest.json").read_text())
    axes = list(manifest["points"][0].keys()) if manifest["points"] else []
    written = []
    for axis in axes:
        others = [a for a in axes if a != axis]
        fig, panels = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6))
        groups = summary.groupby(others) if others else [((), summary)]
        for label, df in groups:
            df = df.sort_values(axis)
            x = df[axis].to_numpy(float)
            name = ", ".join(f"{o}={v:g}" for o, v in zip(others, np.atleast_1d(label))) if others else None
            for ax, metric in zip(panels, METRICS):
                if metric.endswith("_rate"):  # fractions of all episodes, Wilson intervals
                    kind = metric.removesuffix("_rate")
                    y, lo, hi = df[metric], df[f"{kind}_ci_low"], df[f"{kind}_ci_high"]
                else:
                    y, lo, hi = df[f"{metric}_mean"], df[f"{metric}_ci_low"], df[f"{metric}_ci_high"]
                line = ax.plot(x, y, "o-", ms=4, label=name)[0]
                ax.fill_between(x, lo.to_numpy(float), hi.to_numpy(float), color=line.get_color(), alpha=0.2)
                ax.set_xlabel(axis)
                ax.set_title(metric + ("" if metric.endswith("_rate") else " (held)"), fontsize=9)
        if others and len(summary.groupby(others)) <= 8:
            panels[0].legend(fontsize=7)
        fig.suptitle(f"{manifest['spec']['name']}: mean and 95 % interval per point "
                     f"(success, drops: Wilson; metrics: t over held episodes)", fontsize=10)
        fig.tight_layout()
        path = out / f"vs_{axis.replace('.', '_')}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def plot_traces(store: Path, picks: list[tuple[int, int]], out: Path | None = None) -> list[Path]:
    """Re-run chosen (point, episode) pairs with logging and draw Fig. 5/7-style traces."""
    from . import experiments
    from .sweep import parse_sweep, point_config

    store = Path(store)
    out = store / "plots" if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = json.loads((store / "manifest.json").read_text())
    spec = parse_sweep({k: v for k, v in manifest["spec"].items() if k != "random"}
                       | ({"random": manifest["spec"]["random"]} if manifest["spec"]["random"]["axes"] else {}))
    written = []
    for p, e in picks:
        if not 0 <= p < len(manifest["points"]):
            raise ValueError(f"--trace {p}:{e}: point must be in 0..{len(manifest['points']) - 1}")
        cfg = point_config(spec, manifest["points"][p])
        m, log, _ = experiments.run_batch(cfg, episodes=[e])
        for fig, fn in (("fig5", experiments.fig5), ("fig7", experiments.fig7)):
            path = out / f"trace_p{p}_e{e}_{fig}.png"
            fn(log, cfg, path, m) if fig == "fig5" else fn(log, cfg, path)
            written.append(path)
    return written
