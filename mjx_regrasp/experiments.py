"""Batched episodes, metrics.json and the paper's figures (5, 6, 7).

    metrics.json = {"episodes": [{metric: value, ...}, ...], "mean": {...}, "counts": {...},
                    "config": {...}, "wall_s": ..., "device": ...}

Error means are taken over episodes that neither dropped nor diverged; those are counted,
never averaged in.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import gait
from . import scene as scene_mod
from .config import FINGERS, Config, config_from_dict, to_dict
from .episode import Episode, metrics

FINGER_LABEL = {"th": "T (thumb)", "ff": "F (fore)", "mf": "M (middle)", "rf": "R (ring)"}
BOOL_METRICS = ("dropped", "diverged", "meets_bounds")


def with_overrides(cfg: Config, **sections) -> Config:
    d = to_dict(cfg)
    for sec, values in sections.items():
        d[sec].update(values)
    return config_from_dict(d)


def run_batch(cfg: Config, batch: int | None = None, scene=None, episodes=None, programs: dict | None = None):
    """Run `batch` episodes (indices 0..batch-1, or the given `episodes`) in MJX;
    returns (metrics, log, wall_s). metrics: name -> (B,); log: field -> (B, T, ...).

    Gains, Algorithm 1 settings and noise enter the compiled program as arrays. `programs`: a
    dict kept between calls (a notebook session): a call that differs from an earlier one only
    in those traced values (controller.*, noise.*, explore.* but N_max, estimator, filter)
    and has the same batch size reuses its compiled program instead of compiling again.
    """
    from .controller import Params
    from .sensors import NoiseParams
    from .sweep import batch_program_key, reuse_program

    idx = jnp.arange(cfg.episode.batch if batch is None else batch) if episodes is None else jnp.asarray(episodes)

    def build():
        sc = scene_mod.make_scene(cfg) if scene is None else scene
        return Episode(sc, cfg).run_batch_fn(), scene_mod.reset(sc, int(idx.size))

    fn, d0 = reuse_program(programs, batch_program_key(cfg, int(idx.size)), build)
    t0 = time.perf_counter()
    final, log = fn(d0, idx, Params.from_config(cfg), NoiseParams.from_config(cfg.noise))
    final = jax.block_until_ready(final)
    wall = time.perf_counter() - t0
    return metrics(final, cfg), {k: np.asarray(v) for k, v in log._asdict().items()}, wall


def summarize(m: dict[str, np.ndarray]) -> tuple[dict, dict]:
    """(mean, counts): booleans as fractions; other metrics over held, finite episodes."""
    ok = ~m["dropped"] & ~m["diverged"]
    mean, counts = {}, {"episodes": int(ok.size), "dropped": int(m["dropped"].sum()),
                        "diverged": int(m["diverged"].sum()), "held": int(ok.sum())}
    for k, v in m.items():
        v = np.asarray(v)
        if k in BOOL_METRICS:
            mean[k] = float(v.mean())
        else:
            mean[k] = float(v[ok].mean()) if ok.any() else math.nan
    return mean, counts


def metrics_document(cfg: Config, m: dict, wall_s: float, extra_episode: dict | None = None) -> dict:
    n = len(m["dropped"])
    eps = []
    for i in range(n):
        row = {"episode": i}
        for k, v in m.items():
            x = np.asarray(v)[i]
            row[k] = bool(x) if x.dtype == bool else (int(x) if np.issubdtype(x.dtype, np.integer) else float(x))
        for k, v in (extra_episode or {}).items():
            row[k] = v[i] if not isinstance(v[i], np.generic) else v[i].item()
        eps.append(row)
    mean, counts = summarize(m)
    from .sweep import git_commit

    return {"episodes": eps, "mean": mean, "counts": counts, "config": to_dict(cfg), "wall_s": wall_s,
            "device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(),
            "git_commit": git_commit()}


def write_json(path: Path, doc: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=True))
    tmp.replace(path)


# ----------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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
    """Relax R, then rotate with T, F, M: forces planned vs measured; pose vs target."""
    plt = _plt()
    s = gait.schedule(cfg)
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
    fig.suptitle(f"Fig. 5: relax R, rotate {math.degrees(cfg.gait.rotation_step_rad):.0f} deg with T, F, M "
                 f"(episode 0 of {len(ok)})\nrelax + rotate: {frac:.0%} of episodes within 0.1 cm and 0.01 rad; "
                 f"worst {pe.max() * 1e3:.2f} mm, {oe.max():.4f} rad")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return pe, oe


def fig6(logs: dict[str, dict], cfg: Config, path: Path):
    """Ring-finger exploration: manipulability-only vs the 1/2-1/2 superposition."""
    plt = _plt()
    s = gait.schedule(cfg)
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
    plt = _plt()
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    colors = {"th": "tab:red", "ff": "tab:blue", "mf": "tab:green", "rf": "tab:orange"}
    for i, f in enumerate(FINGERS):
        on = log["in_contact"][0, :, i]
        p = log["contact_obj_m"][0, on, i] * 1e3
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, c=colors[f], label=FINGER_LABEL[f])
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    r = cfg.object.radius_m * 1e3
    ax.plot_wireframe(r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v), color="0.8", lw=0.4)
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
    names = gait.state_names(gait.schedule(cfg))
    fig.suptitle(f"Fig. 7: full sequence {' - '.join(names)} (episode 0); shading: relax, move, explore, regrip")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------- commands

REPRODUCE_DEFAULTS = {
    "fig5": {"episode": {"batch": 64, "log_every": 1}},
    # fig6 studies the exploration alone (the paper's Fig. 6): a faster slide (eta 2e-4) shows
    # the trend within N_max; over whole gait cycles that eta costs bounds (see README)
    "fig6": {"episode": {"batch": 16, "log_every": 1}, "gait": {"max_visits": 1}, "explore": {"eta": 2e-4}},
    "fig7": {"episode": {"batch": 8, "log_every": 2}},
}


def run_episodes(cfg: Config, out: Path) -> dict:
    m, log, wall = run_batch(cfg)
    doc = metrics_document(cfg, m, wall)
    write_json(out / "metrics.json", doc)
    fig5(log, cfg, out / "trace_fig5_style.png", m)
    fig7(log, cfg, out / "trace_fig7_style.png")
    return doc


def reproduce(name: str, cfg: Config, out: Path) -> dict:
    if name == "fig5":
        m, log, wall = run_batch(cfg)
        pe, oe = fig5(log, cfg, out / "fig5.png", m)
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
        fig6(logs, cfg, out / "fig6.png")
        c, m, wall, _ = docs[0]
        merged = {k: np.concatenate([d[1][k] for d in docs]) for k in m}
        labels = np.array([d[3] for d in docs for _ in range(len(d[1]["dropped"]))], dtype=object)
        doc = metrics_document(cfg, merged, sum(d[2] for d in docs), {"objective": labels})
        doc["mean_by_objective"] = {d[3]: summarize(d[1])[0] for d in docs}
    elif name == "fig7":
        m, log, wall = run_batch(cfg)
        fig7(log, cfg, out / "fig7.png")
        doc = metrics_document(cfg, m, wall)
    else:
        raise ValueError(f"unknown figure {name!r}; choose fig5, fig6 or fig7")
    write_json(out / "metrics.json", doc)
    return doc
