"""The shipped benchmark (sweeps/benchmark.toml): every episode's object, task and sensing
drawn from one stated distribution ([randomize]), run at the defaults, and reported as
held, within-both-bounds and no-grasp rates with Wilson 95 % intervals, overall and per
stratum (shape, step sign, step size, gait cycles, mass, friction, size), with a figure.

    mjx-regrasp benchmark --out runs/bench                  # the file's validation seed
    mjx-regrasp benchmark --out runs/tune --set seed=0      # the tuning seed

Seeds: 0 is for tuning, 1 (the file's) for reporting: a default is chosen on one and
reported on the other. `report(store)` works on any finished store whose episodes carry
the benchmark's drawn columns.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import matplotlib

if "inline" not in os.environ.get("MPLBACKEND", ""):  # headless: figures are files (a Jupyter
    matplotlib.use("Agg")  # kernel's inline backend is kept, so notebooks show their plots)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_regrasp.study import store as store_mod  # noqa: E402
from mjx_regrasp.study.experiments import SWEEPS_DIR  # noqa: E402
from mjx_regrasp.study.stats import wilson_interval  # noqa: E402

BENCHMARK_FILE = SWEEPS_DIR / "benchmark.toml"
DRAWN = "randomize."
# stratum -> (drawn column, band edges; None: one band per value). Bands are closed on the left.
STRATA = {
    "shape": ("object.shape", None),
    "step sign": ("gait.rotation_step_rad", "sign"),
    "step size (deg)": ("gait.rotation_step_rad", [2.0, 4.0, 6.0, 8.0, 10.0]),
    "gait cycles": ("gait.cycles", [1, 2, 4, 7]),
    "mass (g)": ("object.mass_kg", [20.0, 50.0, 100.0, 200.0]),
    "friction": ("object.friction", [0.4, 0.7, 1.2, 2.0]),
    "largest extent (cm)": ("object.extent_m", [3.0, 4.0, 5.0, 6.0, 7.0]),
    "vision latency (cycles)": ("noise.vision_latency_cycles", None),
}
SCALE_TO_SHOWN = {"gait.rotation_step_rad": math.degrees(1.0), "object.mass_kg": 1e3, "object.extent_m": 100.0}
RATES = ("held", "within_bounds", "no_grasp")


def outcomes(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per episode: held (ran and neither dropped nor diverged), within both bounds (and held),
    no grasp (grasp synthesis found none: nothing ran)."""
    no_grasp = episodes["no_grasp"].fillna(False).astype(bool)
    lost = episodes["dropped"].fillna(False).astype(bool) | episodes["diverged"].fillna(False).astype(bool)
    held = ~no_grasp & ~lost
    return pd.DataFrame({"held": held, "within_bounds": held & episodes["meets_bounds"].fillna(False).astype(bool),
                         "no_grasp": no_grasp}, index=episodes.index)


def rates(flags: pd.DataFrame) -> dict:
    """n, and each rate with its Wilson interval: held and within-bounds over the episodes
    where a grasp exists (what the targets are stated on), no-grasp over all."""
    n_all = len(flags)
    graspable = flags[~flags["no_grasp"]]
    row = {"n": n_all, "n_grasped": len(graspable)}
    for rate in RATES:
        base = flags if rate == "no_grasp" else graspable
        k, n = int(base[rate].sum()), len(base)
        lo, hi = wilson_interval(k, n)
        row.update({rate: k / n if n else math.nan, f"{rate}_ci_low": lo, f"{rate}_ci_high": hi})
    return row


def _band_labels(values: pd.Series, edges) -> pd.Series:
    if edges is None:
        return values.astype(str)
    if edges == "sign":
        return pd.Series(np.where(values < 0, "negative", "positive"), index=values.index)
    cut = pd.cut(values, bins=edges, right=False, include_lowest=True)
    return cut.astype(str)


def strata(episodes: pd.DataFrame) -> pd.DataFrame:
    """One row overall, then one per band of each stratum present: stratum, band, n,
    n_grasped, and held / within_bounds / no_grasp with their intervals."""
    flags = outcomes(episodes)
    rows = [{"stratum": "all", "band": "all", **rates(flags)}]
    for name, (key, edges) in STRATA.items():
        col = DRAWN + key
        if col not in episodes:
            continue
        values = episodes[col]
        if key in SCALE_TO_SHOWN:
            values = values.abs() * SCALE_TO_SHOWN[key] if edges != "sign" else values
        labels = _band_labels(values, edges)
        for band in sorted(labels.unique(), key=lambda b: (len(b), b)):
            rows.append({"stratum": name, "band": band, **rates(flags[labels == band])})
    return pd.DataFrame(rows)


def one_cycle(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes whose task is one gait cycle (the within-bounds target's set)."""
    col = DRAWN + "gait.cycles"
    return episodes[episodes[col] == 1] if col in episodes else episodes


def figure(table: pd.DataFrame, path: Path, title: str) -> Path:
    """Held and within-both-bounds rates with their intervals, per stratum band."""
    parts = [s for s in table["stratum"].unique()]
    fig, axes = plt.subplots(1, len(parts), figsize=(2.2 + 1.2 * len(parts) * 1.6, 3.8), sharey=True,
                             gridspec_kw={"width_ratios": [max(1, (table["stratum"] == s).sum()) for s in parts]})
    for ax, s in zip(np.atleast_1d(axes), parts):
        t = table[table["stratum"] == s]
        x = np.arange(len(t))
        for rate, colour, dx in (("held", "tab:blue", -0.15), ("within_bounds", "tab:green", 0.15)):
            y = t[rate].to_numpy(float)
            err = np.stack([y - t[f"{rate}_ci_low"], t[f"{rate}_ci_high"] - y])
            ax.errorbar(x + dx, y, yerr=err, fmt="o", color=colour, capsize=2, label=rate.replace("_", " "))
        ax.set_xticks(x, [f"{b}\n(n={n})" for b, n in zip(t["band"], t["n_grasped"])], rotation=60, fontsize=7)
        ax.set_title(s, fontsize=9)
        ax.set_ylim(-0.03, 1.03)
        ax.axhline(0.95, color="grey", lw=0.6, ls=":")
    np.atleast_1d(axes)[0].set_ylabel("fraction of episodes with a grasp")
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def report(store_dir: Path) -> dict:
    """strata.csv, strata_one_cycle.csv, strata.png and benchmark.json in the store; returns
    the json document (overall and one-cycle rates)."""
    store_dir = Path(store_dir)
    episodes = pd.read_parquet(store_dir / "episodes.parquet")
    manifest = store_mod.read_manifest(store_dir)
    table, single = strata(episodes), strata(one_cycle(episodes))
    store_mod.write_atomic(store_dir / "strata.csv", lambda p: table.to_csv(p, index=False))
    store_mod.write_atomic(store_dir / "strata_one_cycle.csv", lambda p: single.to_csv(p, index=False))
    seed = manifest["spec"]["seed"]
    figure(table, store_dir / "strata.png",
           f"{manifest['spec']['name']}, seed {seed}: held and within both bounds by stratum (Wilson 95 %)")
    worst = table[table["stratum"] != "all"].nsmallest(1, "held").iloc[0] if len(table) > 1 else table.iloc[0]
    doc = {"seed": seed, "episodes": int(len(episodes)), "overall": table.iloc[0].to_dict(),
           "one_cycle": single.iloc[0].to_dict(),
           "worst_stratum": {"stratum": worst["stratum"], "band": worst["band"], "held": worst["held"],
                             "n_grasped": int(worst["n_grasped"])}}
    store_mod.write_json(store_dir / "benchmark.json", json.loads(json.dumps(doc, default=float)))
    return doc


def format_table(table: pd.DataFrame) -> str:
    """The strata as text: rate [low, high] for each."""
    def cell(r, rate):
        return f"{r[rate]:.3f} [{r[f'{rate}_ci_low']:.3f}, {r[f'{rate}_ci_high']:.3f}]"

    lines = [f"{'stratum':24s} {'band':14s} {'n':>5s} {'held':>22s} {'within bounds':>22s} {'no grasp':>22s}"]
    for _, r in table.iterrows():
        lines.append(f"{r['stratum']:24s} {str(r['band']):14s} {int(r['n']):5d} {cell(r, 'held'):>22s} "
                     f"{cell(r, 'within_bounds'):>22s} {cell(r, 'no_grasp'):>22s}")
    return "\n".join(lines)
