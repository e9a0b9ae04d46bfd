"""One summary of episodes, for metrics.json and a sweep's summary.csv alike: per group,
counts, success and drop rates with Wilson 95 % intervals, and the mean of every metric
with its t 95 % interval over HELD episodes only (a dropped or diverged episode is counted,
never averaged in)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

SUCCESS = "meets_bounds"
FLAGS = ("dropped", "diverged", "no_grasp", SUCCESS)
ID_COLUMNS = ("point", "episode", "seed", "grasp_error")


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mean_interval(x, confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): Student t interval; nan bounds below two samples."""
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


def summarize_group(df: pd.DataFrame, metric_cols: list[str]) -> dict:
    """A point without a grasp (`no_grasp`: grasp synthesis found none, nothing ran) counts
    in n as a failure, neither held nor dropped."""
    no_grasp = df["no_grasp"].fillna(False).astype(bool) if "no_grasp" in df else pd.Series(False, index=df.index)
    dropped, diverged = df["dropped"].fillna(False).astype(bool), df["diverged"].fillna(False).astype(bool)
    held = ~(dropped | diverged | no_grasp)
    n = len(df)
    row = {"n": n, "dropped": int(dropped.sum()), "diverged": int(diverged.sum()), "no_grasp": int(no_grasp.sum()),
           "held": int(held.sum())}
    k = int((df[SUCCESS].fillna(False).astype(bool) & held).sum())
    lo, hi = wilson_interval(k, n)
    row.update({"success_rate": k / n, "success_ci_low": lo, "success_ci_high": hi})
    lo, hi = wilson_interval(row["dropped"], n)
    row.update({"drop_rate": row["dropped"] / n, "drop_ci_low": lo, "drop_ci_high": hi})
    for c in metric_cols:
        m, lo, hi = mean_interval(df.loc[held, c].to_numpy())
        row.update({f"{c}_mean": m, f"{c}_ci_low": lo, f"{c}_ci_high": hi})
    return row


RANDOMIZED_PREFIX = "randomize."  # a sweep's per-episode drawn values: inputs, not metrics
RANDOMIZED_BINS = 4


def metric_columns(episodes: pd.DataFrame, exclude=()) -> list[str]:
    skip = {*ID_COLUMNS, *FLAGS, *exclude}
    return [c for c in episodes.columns if c not in skip and not c.startswith(RANDOMIZED_PREFIX)
            and pd.api.types.is_numeric_dtype(episodes[c])]


def summarize_randomized(episodes: pd.DataFrame, drawn: list[str], carry=(),
                         bins: int = RANDOMIZED_BINS) -> pd.DataFrame:
    """Per point and per drawn value (domain randomisation), the summary in `bins` quantile
    bins of that value (a choice, or a number with at most `bins` values: one bin a value):
    columns randomized (the key), bin, bin_low, bin_high, then as summarize."""
    parts = []
    for col in drawn:
        df = episodes.copy()
        if not pd.api.types.is_numeric_dtype(df[col]) or df[col].nunique() <= bins:
            values = sorted(df[col].unique())
            df["bin"] = [values.index(v) for v in df[col]]
            edges = {i: (v, v) for i, v in enumerate(values)}
        else:
            cut = pd.qcut(df[col], q=bins, duplicates="drop")
            df["bin"] = cut.cat.codes
            edges = {i: (iv.left, iv.right) for i, iv in enumerate(cut.cat.categories)}
        s = summarize(df, by=["point", "bin"], carry=list(carry))
        s.insert(0, "randomized", col.removeprefix(RANDOMIZED_PREFIX))
        s.insert(3, "bin_low", [edges[b][0] for b in s["bin"]])
        s.insert(4, "bin_high", [edges[b][1] for b in s["bin"]])
        parts.append(s)
    return pd.concat(parts, ignore_index=True)


def summarize(episodes: pd.DataFrame, by: list[str] = (), carry: list[str] = ()) -> pd.DataFrame:
    """One row per group of `by` (one row in all for by=[]), columns as in the module doc;
    `carry` columns (a sweep point's axis values) are copied from each group's first row.
    Non-numeric columns (labels) are neither grouped nor averaged unless named."""
    by, carry = list(by), list(carry)
    metric_cols = metric_columns(episodes, exclude=by + carry)
    if not by:
        return pd.DataFrame([summarize_group(episodes, metric_cols)])
    rows = []
    for key, df in episodes.groupby(by, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(by, key)), **{c: df[c].iloc[0] for c in carry}, **summarize_group(df, metric_cols)})
    return pd.DataFrame(rows)
