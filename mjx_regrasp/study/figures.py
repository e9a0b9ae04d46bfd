"""Figures, drawn from results only (nothing here runs an episode): the paper's Figs. 5, 6
and 7 from episode logs, and a sweep store's metrics against every swept axis with their
95 % intervals (success and drops: Wilson; metrics: t over held episodes)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

if "inline" not in os.environ.get("MPLBACKEND", ""):  # headless: figures are files (a Jupyter
    matplotlib.use("Agg")  # kernel's inline backend is kept, so notebooks show their plots)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from mjx_regrasp.config import FINGERS, Config  # noqa: E402
from mjx_regrasp.controller import gait  # noqa: E402
from mjx_regrasp.study.stats import mean_interval, wilson_interval  # noqa: E402
from mjx_regrasp.study.store import read_manifest  # noqa: E402
from mjx_regrasp.world import objects  # noqa: E402
from mjx_regrasp.world.episode import controller_spec  # noqa: E402

FINGER_LABEL = {"th": "T (thumb)", "ff": "F (fore)", "mf": "M (middle)", "rf": "R (ring)"}


def _time_s(log, cfg):
    return log["t"][0] * cfg.sim.control_dt_s


def _shade_phases(ax, log, cfg, ep=0):
    colors = {gait.FIXED: "0.85", gait.SETTLE: "0.93", gait.RELAX: "#fde2c8", gait.MOVE: "#d6e8fa",
              gait.EXPLORE: "#dff2d8", gait.REGRIP: "#f3d9f0", gait.RETURN: "#fff6bf"}
    t = _time_s(log, cfg)
    ph = log["phase"][ep]
    start = 0
    for i in range(1, len(ph) + 1):
        if i == len(ph) or ph[i] != ph[start]:
            ax.axvspan(t[start], t[min(i, len(t) - 1)], color=colors[int(ph[start])], lw=0, zorder=0)
            start = i


def window_errors(log, cfg, t0: int, t1: int):
    """Max position/orientation error per episode over control cycles [t0, t1)."""
    sel = (log["t"][0] >= t0) & (log["t"][0] < t1)
    return log["position_error_m"][:, sel].max(1), log["orientation_error_rad"][:, sel].max(1)


def fig5(log, cfg: Config, path: Path, m: dict):
    """The first finger visit (the paper's: relax R, then rotate with T, F, M): forces planned
    vs measured; pose vs target."""
    s = gait.schedule(controller_spec(cfg))
    t_end = s.fixed + s.settle + s.relax + s.move
    sel = log["t"][0] < t_end
    t = _time_s(log, cfg)[sel]
    window = {k: v[:, sel] for k, v in log.items()}
    fig, axes = plt.subplots(4, 2, figsize=(12, 10), sharex=True)
    for i, f in enumerate(FINGERS):
        ax = axes[i, 0]
        _shade_phases(ax, window, cfg)
        ax.plot(t, log["planned_force_n"][0, sel, i], "r-", lw=1.5, label="planned")
        ax.plot(t, log["measured_force_n"][0, sel, i], "b:", lw=1, label="measured (noisy)")
        ax.plot(t, log["true_force_n"][0, sel, i], "k-", lw=0.6, alpha=0.6, label="true")
        ax.set_ylabel(f"{FINGER_LABEL[f]}\nnormal force [N]")
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
    pos = (log["object_pos_m"][0, sel] - log["target_pos_m"][0, sel]) * 1e3
    for k, name in enumerate("xyz"):
        ax = axes[k, 1]
        _shade_phases(ax, window, cfg)
        ax.plot(t, log["object_pos_m"][0, sel, k] * 1e3, "b:", label="actual")
        ax.plot(t, log["target_pos_m"][0, sel, k] * 1e3, "r-", label="target")
        ax.set_ylabel(f"object {name} [mm]\n(error max {np.abs(pos[:, k]).max():.2f})")
    ax = axes[3, 1]
    _shade_phases(ax, window, cfg)
    ax.plot(t, np.degrees(log["rotation_rad"][0, sel]), "b:", label="actual")
    ax.plot(t, np.degrees(log["target_rotation_rad"][0, sel]), "r-", label="target")
    ax.set_ylabel("rotation about object x [deg]")
    ax.legend(loc="upper left", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    # the paper's bounds are on relaxing R and rotating with T, F, M (the release transient
    # before it is phase 2, stabilisation, and is shown but not scored)
    pe, oe = window_errors(log, cfg, s.fixed + s.settle, t_end)
    ok = ~m["dropped"]
    frac = float(((pe < cfg.episode.position_bound_m) & (oe < cfg.episode.orientation_bound_rad) & ok).mean())
    first = FINGERS[s.order[0]]  # the paper's gait relaxes R first; the default gait, T
    others = ", ".join(FINGER_LABEL[f][0] for f in FINGERS if f != first)
    fig.suptitle(f"Fig. 5: relax {FINGER_LABEL[first][0]}, rotate {math.degrees(cfg.gait.rotation_step_rad):.0f} deg "
                 f"with {others} "
                 f"(episode 0 of {len(ok)})\nrelax + rotate: {frac:.0%} of episodes within 0.1 cm and 0.01 rad; "
                 f"worst {pe.max() * 1e3:.2f} mm, {oe.max():.4f} rad")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return pe, oe


def fig6(logs: dict[str, dict], cfg: Config, path: Path):
    """Ring-finger exploration: manipulability-only vs the 1/2-1/2 superposition."""
    s = gait.schedule(controller_spec(cfg))
    t0 = s.fixed + s.settle + s.relax + s.move
    t1 = t0 + s.explore
    ring = FINGERS.index("rf")
    fig, axes = plt.subplots(1, 4, figsize=(16, 4))
    style = {"manipulability": ("r-", "manipulability only"), "superposition": ("b:", "1/2 phi_m + 1/2 phi_s")}
    for name, log in logs.items():
        sel = (log["t"][0] >= t0) & (log["t"][0] < t1)
        k = (log["t"][0][sel] - t0)
        series = {
            "manipulability phi_m (R)": log["phi_m"][:, sel, ring],
            "grasp stability phi_s": log["phi_s"][:, sel],
            "smallest singular value of G": log["sigma_min"][:, sel],
            "superposed 1/2 phi_m + 1/2 phi_s": 0.5 * log["phi_m"][:, sel, ring] + 0.5 * log["phi_s"][:, sel],
        }
        ls, label = style[name]
        for ax, (title, y) in zip(axes, series.items()):
            mu = y.mean(0)
            ax.plot(k, mu, ls, lw=1.8, label=f"{label} (mean of {y.shape[0]})")
            ax.fill_between(k, np.percentile(y, 25, 0), np.percentile(y, 75, 0), color=ls[0], alpha=0.12)
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("control cycles into the exploration")
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 6: ring finger exploring (normalised measures, bands: interquartile range)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig7(log, cfg: Config, path: Path):
    """A full sequence, every finger exploring in turn: contact cloud, phi_m and phi_s."""
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    colors = {"th": "tab:red", "ff": "tab:blue", "mf": "tab:green", "rf": "tab:orange"}
    for i, f in enumerate(FINGERS):
        on = log["in_contact"][0, :, i]
        p = log["contact_obj_m"][0, on, i] * 1e3
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, c=colors[f], label=FINGER_LABEL[f])
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    dirs = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
    surf = objects.surface(cfg.object, dirs.reshape(-1, 3))[0].reshape(dirs.shape) * 1e3  # the object's own shape
    ax.plot_wireframe(surf[..., 0], surf[..., 1], surf[..., 2], color="0.8", lw=0.4)
    ax.set_title("contact points, object frame [mm]")
    ax.legend(fontsize=7, loc="upper left")
    t = _time_s(log, cfg)
    active = log["active"][0]
    phi_m_active = np.where(active >= 0, np.take_along_axis(log["phi_m"][0], np.maximum(active, 0)[:, None], 1)[:, 0],
                            np.nan)
    for k, (y, title) in enumerate([(phi_m_active, "manipulability of the active finger"),
                                    (log["phi_s"][0], "grasp stability of the next passive set")]):
        ax2 = fig.add_subplot(1, 3, 2 + k)
        _shade_phases(ax2, log, cfg)
        ax2.plot(t, y, "k-", lw=1)
        ax2.set_title(title, fontsize=10)
        ax2.set_xlabel("time [s]")
    names = gait.state_names(gait.schedule(controller_spec(cfg)))
    fig.suptitle(f"Fig. 7: full sequence {' - '.join(names)} (episode 0); shading: relax, move, explore, regrip")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _rotation_about_x_rad(quats: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Rotation (rad) about the object's own x axis from q0 to each of quats (w x y z), unwrapped."""
    xyzw = lambda q: np.roll(np.asarray(q, float), -1, axis=-1)  # noqa: E731  (scipy's order)
    rel = Rotation.from_quat(xyzw(q0)).inv() * Rotation.from_quat(xyzw(quats))
    return np.unwrap(rel.as_rotvec()[:, 0])


def estimator_trace(log, cfg: Config, path: Path, episode: int = 0, title: str = "") -> Path:
    """One episode's object pose: the truth, the estimator's belief and the vision frames as
    they were delivered (noisy, late, biased), and the errors of belief and vision against the
    state the cycle began from (the logged estimate_* and vision_* errors)."""
    t = _time_s(log, cfg)
    fresh = log["vision_fresh"][episode].astype(bool)
    p0, q0 = log["object_pos_m"][episode, 0], log["object_quat"][episode, 0]
    fig, axes = plt.subplots(2, 3, figsize=(15, 6.5), sharex=True)
    for k, axis in enumerate("xyz"):
        ax = axes[0, k]
        _shade_phases(ax, log, cfg, episode)
        ax.plot(t[fresh], 1e3 * (log["vision_pos_m"][episode, fresh, k] - p0[k]), ".", ms=3, color="tab:orange",
                label="vision frames")
        ax.plot(t, 1e3 * (log["believed_pos_m"][episode, :, k] - p0[k]), "-", color="tab:blue", lw=1.2, label="belief")
        ax.plot(t, 1e3 * (log["object_pos_m"][episode, :, k] - p0[k]), "k-", lw=1, label="truth")
        ax.set_title(f"object {axis} since the start [mm], palm frame", fontsize=10)
    axes[0, 0].legend(fontsize=7)
    ax = axes[1, 0]
    _shade_phases(ax, log, cfg, episode)
    for key, label, colour in (("vision_quat", "vision frames", "tab:orange"), ("believed_quat", "belief", "tab:blue"),
                               ("object_quat", "truth", "k")):
        rot = np.degrees(_rotation_about_x_rad(log[key][episode], q0))
        style = dict(ls="", marker=".", ms=3) if key == "vision_quat" else dict(lw=1)
        ax.plot(t[fresh] if key == "vision_quat" else t, rot[fresh] if key == "vision_quat" else rot, color=colour,
                label=label, **style)
    ax.plot(t, np.degrees(log["target_rotation_rad"][episode]), "g--", lw=0.8, label="target")
    ax.set_title("rotation about the object's x axis [deg]", fontsize=10)
    ax.legend(fontsize=7)
    for ax, (unit, scale, est, vis) in zip(axes[1, 1:], (
            ("position error [mm]", 1e3, "estimate_pos_error_m", "vision_pos_error_m"),
            ("orientation error [deg]", math.degrees(1.0), "estimate_rot_error_rad", "vision_rot_error_rad"))):
        _shade_phases(ax, log, cfg, episode)
        ax.plot(t, scale * log[vis][episode], color="tab:orange", lw=0.8, label="vision")
        ax.plot(t, scale * log[est][episode], color="tab:blue", lw=1.2, label="belief")
        ax.set_title(unit + " against the truth", fontsize=10)
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or f"episode {episode}: the estimator's belief, the vision frames and the truth")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


# ----------------------------------------------------------------- sweeps

METRICS = ("success_rate", "drop_rate", "position_error_max_m", "orientation_error_max_rad", "rotation_achieved_rad",
           "force_error_rms_n", "regrasps_completed")


def _label(v) -> str:
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(f"{float(x) * 1e3:g}" for x in v) + "] mm" if len(v) and not isinstance(v[0], str) \
            else str(list(v))
    return f"{v:g}" if isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) else str(v)


def _metric_panel(ax, x, df, metric, label):
    if metric.endswith("_rate"):  # fractions of all episodes, Wilson intervals
        kind = metric.removesuffix("_rate")
        y, lo, hi = df[metric], df[f"{kind}_ci_low"], df[f"{kind}_ci_high"]
    else:
        y, lo, hi = df[f"{metric}_mean"], df[f"{metric}_ci_low"], df[f"{metric}_ci_high"]
    line = ax.plot(x, y, "o-", ms=4, label=label)[0]
    ax.fill_between(x, lo.to_numpy(float), hi.to_numpy(float), color=line.get_color(), alpha=0.2)
    ax.set_title(metric + ("" if metric.endswith("_rate") else " (held)"), fontsize=9)


def plot_sweep(store: Path, out: Path | None = None) -> list[Path]:
    """Every metric against every swept axis (numbers on a numeric scale, strings and
    booleans as categories; list values such as half extents only label the lines), and,
    when the object's shape is swept, success and drops against its size per shape."""
    store = Path(store)
    out = store / "plots" if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = pd.read_parquet(store / "summary.parquet")
    manifest = read_manifest(store)
    axes = list(manifest["points"][0].keys()) if manifest["points"] else []
    for a in axes:  # list-valued axes as labels (hashable, readable)
        if summary[a].map(lambda v: isinstance(v, (list, tuple, np.ndarray))).any():
            summary[a] = summary[a].map(_label)
    numeric = {a: pd.api.types.is_numeric_dtype(summary[a]) and not pd.api.types.is_bool_dtype(summary[a])
               for a in axes}
    written = []
    title = (f"{manifest['spec']['name']}: mean and 95 % interval per point "
             f"(success, drops: Wilson; metrics: t over held episodes)")
    for axis in axes:
        if not numeric[axis] and summary[axis].nunique() > 12:
            continue  # a label per point: nothing to draw a line through
        others = [a for a in axes if a != axis]
        fig, panels = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6))
        cats = sorted(summary[axis].unique(), key=str) if not numeric[axis] else None
        groups = summary.groupby(others) if others else [((), summary)]
        for label, df in groups:
            df = df.sort_values(axis) if numeric[axis] else df.assign(_x=df[axis].map(cats.index)).sort_values("_x")
            x = df[axis].to_numpy(float) if numeric[axis] else df["_x"].to_numpy(float)
            name = ", ".join(f"{o}={_label(v)}" for o, v in zip(others, np.atleast_1d(label))) if others else None
            for ax, metric in zip(panels, METRICS):
                _metric_panel(ax, x, df, metric, name)
                ax.set_xlabel(axis)
                if cats is not None:
                    ax.set_xticks(range(len(cats)), [str(c) for c in cats], rotation=30, fontsize=7)
        if others and len(summary.groupby(others)) <= 8:
            panels[0].legend(fontsize=7)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        path = out / f"vs_{axis.replace('.', '_')}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    if "object.shape" in axes and "object_extent_m" in summary:
        written.append(plot_shapes(summary, manifest, out / "shapes.png"))
    return written


def plot_shapes(summary: pd.DataFrame, manifest: dict, path: Path) -> Path:
    """Held, success (within the bounds), drop and no-grasp rates against the object's size,
    one line per shape (and per value of any other axis), Wilson 95 % intervals."""
    axes = [a for a in manifest["points"][0] if a not in ("object.shape", "object.half_extents_m")]
    summary = summary.copy()
    ci = np.array([wilson_interval(h, n) for h, n in zip(summary["held"], summary["n"])])
    summary["held_rate"] = summary["held"] / summary["n"]
    summary["held_ci_low"], summary["held_ci_high"] = ci[:, 0], ci[:, 1]
    fig, panels = plt.subplots(1, 4, figsize=(17, 4.2), sharey=True)
    keys = ["object.shape", *axes]
    for label, df in summary.groupby(keys):
        label = label if isinstance(label, tuple) else (label,)
        df = df.sort_values("object_extent_m")
        x = df["object_extent_m"].to_numpy(float) * 100
        name = ", ".join([str(label[0])] + [f"{a}={_label(v)}" for a, v in zip(axes, label[1:])])
        for ax, metric in zip(panels, ("held_rate", "success_rate", "drop_rate")):
            _metric_panel(ax, x, df, metric, name)
        panels[3].plot(x, df["no_grasp"] / df["n"], "o-", ms=4, label=name)
    panels[1].set_title("success_rate (held, within both bounds)", fontsize=9)
    panels[3].set_title("no grasp found (fraction)", fontsize=9)
    for ax in panels:
        ax.set_xlabel("object size across [cm]")
    fig.legend(*panels[0].get_legend_handles_labels(), loc="lower center", ncol=4, fontsize=7)
    fig.suptitle(f"{manifest['spec']['name']}: by shape and size (Wilson 95 %)", fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def learning_curve(history: pd.DataFrame, params, path: Path, title: str = "") -> Path:
    """A tune run (study/tune.py): the centre's mean episode score with its 95 % interval and
    the perturbed candidates' mean, per iteration; below, each tuned value's place within its
    bounds (0 = low, 1 = high; log-scaled where the key is searched in log)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    it = history["iteration"].to_numpy()
    top.fill_between(it, history["score_centre_ci_low"], history["score_centre_ci_high"], color="tab:blue",
                     alpha=0.2, lw=0)
    top.plot(it, history["fitness_centre"], "o-", color="tab:blue", ms=3, label="centre (95 % interval)")
    top.plot(it, history["fitness_perturbed_mean"], "-", color="tab:orange", lw=1, label="perturbed, mean")
    top.set_ylabel("mean episode score")
    top.legend(fontsize=8)
    for p in params:
        bottom.plot(it, p.place(history[p.key].to_numpy(float)), "o-", ms=3,
                    label=f"{p.key} [{p.low:g}, {p.high:g}]{' log' if p.log else ''}")
    bottom.set_ylim(-0.03, 1.03)
    bottom.set_xlabel("iteration")
    bottom.set_ylabel("place within bounds")
    bottom.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


GRADIENT_STUDY = (("explore_cycles", "cycles to the stop test (mean over visits)"),
                  ("explore_gain_time", "gain's mean arrival, cycles (mean over visits)"),
                  ("explore_phi_gain", "gain of phi (mean over visits)"),
                  ("slide_distance_m", "slide over the object (mm)"))


def gradient_study(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (estimator, filter) point of a gradient_estimators store: drops and within both
    bounds with their Wilson intervals; cycles to the stop test, the gain's mean arrival (scoring._per_visit) and the
    gain of phi (each episode's mean over its visits) and the slide distance, with t
    intervals over held episodes."""
    rows = []
    keys = ["explore.estimator", "explore.filter"]
    for (est, filt), df in episodes.groupby(keys, sort=False):
        lost = df["dropped"].astype(bool) | df["diverged"].astype(bool)
        held = df[~lost]
        within = ~lost & df["meets_bounds"].astype(bool)
        row = {"estimator": est, "filter": filt, "n": len(df)}
        for name, flags in (("dropped", lost), ("within_bounds", within)):
            lo, hi = wilson_interval(int(flags.sum()), len(df))
            row.update({name: int(flags.sum()), f"{name}_rate": flags.mean(), f"{name}_ci_low": lo,
                        f"{name}_ci_high": hi})
        for metric, _ in GRADIENT_STUDY:
            cols = [c for c in df.columns if c.startswith(metric + "_")] if metric.startswith("explore_") else [metric]
            per_episode = held[cols].mean(axis=1) * (1e3 if metric.endswith("_m") else 1.0)
            m, lo, hi = mean_interval(per_episode)
            row.update({f"{metric}_mean": m, f"{metric}_ci_low": lo, f"{metric}_ci_high": hi})
        rows.append(row)
    return pd.DataFrame(rows)


def gradient_estimators(table: pd.DataFrame, path: Path, title: str = "") -> Path:
    """The gradient-estimator study (gradient_study's table): one panel per measure."""
    labels = [f"{e}\n{f}" for e, f in zip(table["estimator"], table["filter"])]
    x = np.arange(len(table))
    fig, panels = plt.subplots(1, 1 + len(GRADIENT_STUDY), figsize=(4.2 * (1 + len(GRADIENT_STUDY)), 3.8))

    def points(ax, metric, key, **kw):
        y = table[key].to_numpy(float)
        err = np.stack([y - table[f"{metric}_ci_low"].to_numpy(float), table[f"{metric}_ci_high"].to_numpy(float) - y])
        ax.errorbar(x, y, yerr=np.nan_to_num(err), fmt="o", capsize=3, **kw)
        ax.set_xticks(x, labels, fontsize=7)

    points(panels[0], "within_bounds", "within_bounds_rate", color="tab:green", label="within both bounds")
    points(panels[0], "dropped", "dropped_rate", color="tab:red", label="dropped")
    panels[0].set_ylim(-0.03, 1.03)
    panels[0].legend(fontsize=7)
    panels[0].set_title("fraction of episodes (Wilson 95 %)", fontsize=9)
    for ax, (metric, name) in zip(panels[1:], GRADIENT_STUDY):
        points(ax, metric, f"{metric}_mean")
        ax.set_title(name, fontsize=9)
    fig.suptitle(title or "gradient estimators: mean and 95 % interval (t over held episodes)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
