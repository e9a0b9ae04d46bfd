"""mjx-regrasp: hold | episode | reproduce | sweep | benchmark | tune | plot | render | replay | bench
(`mjx-regrasp CMD -h`).

Every command takes `--set section.key=value` overrides of the config (the sweep command:
of its base config; the sweep file's own keys, e.g. episodes_per_point, keep their names).
A bad key or value exits with code 2 and one message naming the key and what is allowed.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mjx_regrasp.backends.xla import enable_compilation_cache, init_distributed
from mjx_regrasp.config import (
    FINGERS,
    ConfigError,
    config_from_dict,
    leaves_impl_auto,
    load_config,
    merge_overrides,
    read_toml,
    to_dict,
)
from mjx_regrasp.study import bench, benchmark, experiments, figures, limits, tune
from mjx_regrasp.study.store import fresh_dir, locked, staging, write_atomic, write_json
from mjx_regrasp.study.sweep import run_sweep
from mjx_regrasp.study.sweep_spec import load_sweep
from mjx_regrasp.world import rollout, scene
from mjx_regrasp.world.render import render_scene, replay
from mjx_regrasp.world.scene import ModelError, fastest_impl, resolve_impl


def _hold(args) -> int:
    """The grasp-and-hold check is an MJX rollout (rollout.py): sim.impl auto means jax on a
    CPU here (C MuJoCo has no such rollout; asked for explicitly it is refused)."""
    raw = merge_overrides({} if args.config is None else read_toml(args.config), args.set)
    if leaves_impl_auto(raw) and fastest_impl() == "mujoco":
        raw = merge_overrides(raw, ["sim.impl=jax"])
    cfg = resolve_impl(config_from_dict(raw))
    if cfg.sim.impl == "mujoco":
        raise ConfigError("hold: sim.impl 'mujoco' has no grasp-and-hold rollout; use 'jax' or 'warp' "
                          "(the episode and sweep commands run on C MuJoCo)")
    h = cfg.hold
    limits.check_batch(h.batch, cfg, with_log=True, what="hold.batch",
                       n_logs=h.fixed_cycles + h.hold_cycles)
    out = fresh_dir(args.out) if args.out else None
    enable_compilation_cache()
    t0 = time.perf_counter()
    sc = scene.make_scene(cfg)
    d0 = scene.reset(sc, h.batch)
    run = rollout.make_batched_hold(sc, h.fixed_cycles, h.hold_cycles, h.seed)
    trace = jax.block_until_ready(run(d0, jnp.arange(h.batch)))
    wall = time.perf_counter() - t0
    pos = np.asarray(trace.object_pos_m)  # (B, T, 3)
    released = pos[:, max(h.fixed_cycles - 1, 0)]
    drift = np.linalg.norm(pos[:, -1] - released, axis=-1)
    finite = np.isfinite(pos).all(axis=(1, 2))
    dropped = ~finite | (drift > h.drop_distance_m)
    tail = slice(-min(10, h.hold_cycles), None)
    meas = np.asarray(trace.obs.normal_force_n)[:, tail]
    true = np.asarray(trace.true_force_n)[:, tail]
    touch = np.asarray(trace.obs.in_contact)[:, tail]
    rows = []
    for i, f in enumerate(FINGERS):
        rows.append(
            {
                "finger": f,
                "in_contact_frac": touch[..., i].mean(),
                "true_force_n": true[..., i].mean(),
                "measured_force_n": meas[..., i].mean(),
                "measured_std_n": meas[..., i].std(),
            }
        )
    table = pd.DataFrame(rows).set_index("finger")
    print(f"grasp-and-hold: {h.batch} episodes, impl={cfg.sim.impl}, {h.fixed_cycles} cycles fixed + "
          f"{h.hold_cycles} released ({cfg.sim.control_dt_s * 1e3:.0f} ms/cycle), {wall:.1f} s wall")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    held_drift_mm = drift[~dropped].mean() * 1e3 if (~dropped).any() else float("nan")
    print(f"object drift after release: mean {held_drift_mm:.2f} mm (held episodes), "
          f"max {np.nanmax(drift) * 1e3:.2f} mm; dropped {int(dropped.sum())}/{h.batch}, "
          f"non-finite {int((~finite).sum())}/{h.batch}")
    if out is not None:
        with staging(out) as tmp:
            table.to_csv(tmp / "hold_summary.csv")
            write_json(tmp / "hold.json",
                       {"config": to_dict(cfg), "drift_m": drift.tolist(), "dropped": dropped.tolist(), "wall_s": wall})
        print(f"wrote {out}/hold_summary.csv, {out}/hold.json")
    return 0


def _print_summary(doc: dict) -> None:
    mean, counts = doc["mean"], doc["counts"]
    print(f"{counts['episodes']} episodes on {doc['backend']} ({doc['device']}), {doc['wall_s']:.1f} s wall: "
          f"held {counts['held']}, dropped {counts['dropped']}, diverged {counts['diverged']}")
    keys = ["rotation_achieved_rad", "position_error_max_m", "orientation_error_max_rad", "force_error_rms_n",
            "regrasps_completed", "meets_bounds"]
    for k in keys:
        print(f"  {k:28s} {mean[k]:.4g}" + ("  (fraction)" if k == "meets_bounds" else "  (mean of held)"))


def _episode(args) -> int:
    if args.from_store is not None:
        return _episode_from_store(args)
    if args.point is not None or args.episode is not None:
        raise ConfigError("episode: --point and --episode go with --from-store DIR")
    cfg = resolve_impl(load_config(args.config, args.set))
    enable_compilation_cache()
    with staging(args.out) as tmp:
        doc = experiments.run_episodes(cfg, tmp)
    _print_summary(doc)
    print(f"wrote {args.out}/metrics.json and plots")
    return 0


def _episode_from_store(args) -> int:
    """One episode of a sweep store again, exactly (its config, seed, index and drawn values):
    its metrics against the store's row, its traces, and with --set episode.log_qpos=true
    its log for `mjx-regrasp replay`."""
    if args.point is None or args.episode is None:
        raise ConfigError("episode --from-store DIR needs --point P and --episode N")
    if args.config is not None:
        raise ConfigError("episode --from-store: the store's config is used; --config is not taken")
    enable_compilation_cache()
    with staging(args.out) as tmp:
        doc = experiments.rerun_store_episode(Path(args.from_store), args.point, args.episode, tmp, args.set)
    _print_summary(doc)
    same = doc["matches_store"]
    print(f"point {args.point}, episode {args.episode}: "
          + ("the same values as the store's row" if same else f"differs from the store's row in {same}"))
    print(f"wrote {args.out}/metrics.json and plots")
    return 0


def _reproduce_figure(figure: str, config: str | None, overrides: list[str], out: Path) -> None:
    merged = {} if config is None else read_toml(config)  # the file's own keys: a gait preset stays under them
    load_config(config)  # the file validated on its own first (its error names it)
    for sec, vals in experiments.REPRODUCE_DEFAULTS[figure].items():
        merged.setdefault(sec, {}).update(vals)
    cfg = resolve_impl(config_from_dict(merged, overrides))
    enable_compilation_cache()
    with staging(out) as tmp:
        doc = experiments.reproduce(figure, cfg, tmp)
    _print_summary(doc)
    if "fig5_fraction_within_bounds" in doc:
        print(f"  fig5 window (relax R + rotate): {doc['fig5_fraction_within_bounds']:.1%} of episodes within "
              f"{cfg.episode.position_bound_m * 100:.1f} cm and {cfg.episode.orientation_bound_rad} rad")
    if "mean_by_objective" in doc:
        for name, mm in doc["mean_by_objective"].items():
            print(f"  {name:15s} explore_phi_gain_0 {mm['explore_phi_gain_0']:.3f}")
    print(f"wrote {out}/{figure}.png and {out}/metrics.json")


def _reproduce(args) -> int:
    if args.figure != "all":
        if args.only:
            raise ConfigError("reproduce: --only goes with 'all'")
        _reproduce_figure(args.figure, args.config, args.set, Path(args.out))
        return 0
    plan = experiments.reproduce_plan(args.only)  # every figure and shipped sweep, or those named
    root = Path(args.out)
    print(f"reproduce all: {', '.join(name for name, _ in plan)} into {root}/ (done ones are kept)")
    for name, sweep_file in plan:
        out = root / name
        if sweep_file is None:
            if (out / "metrics.json").is_file():
                print(f"{name}: done ({out})")
                continue
            _reproduce_figure(name, args.config, args.set, out)
            continue
        if (out / "summary.csv").is_file():
            print(f"{name}: done ({out})")
            continue
        print(f"{name}: mjx-regrasp sweep {sweep_file} --out {out}")
        args_sweep = argparse.Namespace(file=str(sweep_file), out=str(out), set=args.set, resume=out.exists(),
                                        no_progress=args.no_progress, coordinator=None, config=args.config)
        _sweep(args_sweep)
        if name == "benchmark":
            print(benchmark.format_table(pd.read_csv(out / "strata.csv")))
    return 0


def _sweep(args) -> int:
    if args.coordinator:  # first: sim.impl=auto asks JAX for its backend while the file loads
        init_distributed(args.coordinator, args.num_processes, args.process_id)
    spec = load_sweep(args.file, args.set, base_config=args.config)
    out = Path(args.out)
    enable_compilation_cache()
    run_sweep(spec, out, resume=args.resume, progress=not args.no_progress)
    if jax.process_index() != 0:  # process 0 reports; the others computed their shards
        return 0
    summary = pd.read_csv(out / "summary.csv")
    cols = [c for c in summary.columns if c in ("point", "n", "held", "dropped", "diverged", "success_rate",
                                                "success_ci_low", "success_ci_high")]
    axis = [c for c in summary.columns if "." in c and not c.endswith(("_mean", "_ci_low", "_ci_high"))]
    extra = ["position_error_max_m_mean", "orientation_error_max_rad_mean", "rotation_achieved_rad_mean"]
    print(summary[cols[:1] + axis + cols[1:] + [c for c in extra if c in summary]].to_string(index=False))
    figs = figures.plot_sweep(out)
    if spec.name == "benchmark":  # the benchmark file, or one made from it: its per-stratum report
        benchmark.report(out)
        figs.append(out / "strata.png")
    if {"explore.estimator", "explore.filter"} <= {k for a in spec.grid for k in a.keys}:  # the estimator study
        table = figures.gradient_study(pd.read_parquet(out / "episodes.parquet"))
        write_atomic(out / "gradient_study.csv", lambda p: table.to_csv(p, index=False))
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        figs.append(figures.gradient_estimators(table, out / "estimators.png", f"{spec.name}: seed {spec.seed}, "
                                                f"{spec.episodes_per_point} episodes a point"))
    print(f"wrote {out}/episodes.parquet, summary.parquet, summary.csv, manifest.json")
    print(f"figures: {', '.join(str(f) for f in figs)}")
    return 0


def _benchmark(args) -> int:
    spec = load_sweep(args.file, args.set, base_config=args.config)
    out = Path(args.out)
    enable_compilation_cache()
    run_sweep(spec, out, resume=args.resume, progress=not args.no_progress)
    doc = benchmark.report(out)
    table = pd.read_csv(out / "strata.csv")
    print(benchmark.format_table(table))
    one = pd.read_csv(out / "strata_one_cycle.csv").iloc[0]
    print(f"one gait cycle: {int(one['n_grasped'])} episodes with a grasp, within both bounds "
          f"{one['within_bounds']:.3f} [{one['within_bounds_ci_low']:.3f}, {one['within_bounds_ci_high']:.3f}]")
    w = doc["worst_stratum"]
    print(f"worst stratum: {w['stratum']} {w['band']}: held {w['held']:.3f} of {w['n_grasped']}")
    print(f"wrote {out}/strata.csv, strata_one_cycle.csv, strata.png, benchmark.json")
    return 0


def _tune(args) -> int:
    spec = tune.load_tune(args.file, args.set)
    out = Path(args.out)
    limits.check_plan((1 + 2 * spec.pairs) * spec.episodes)
    limits.check_plan(2 * spec.validation_episodes)
    enable_compilation_cache()
    programs: dict = {}  # the last iteration's programs, reused where the next one has the same
    progress = not args.no_progress
    with locked(out):
        state = tune.optimise(spec, out, tune.episode_evaluator(spec, out, programs), resume=args.resume,
                              progress=progress)
        history = pd.read_csv(out / "history.csv")
        figures.learning_curve(history, spec.params, out / "learning_curve.png",
                               f"{spec.name}: seed {spec.seed}, {spec.pairs} pairs x {spec.episodes} episodes")
        print(history[["iteration", "fitness_centre", "score_centre_ci_low", "score_centre_ci_high",
                       "held_centre", "within_bounds_centre", *spec.keys]].to_string(index=False))
        if spec.validation_episodes == 0:
            print(f"wrote {out}/state.json, history.csv, learning_curve.png (no validation: validation_episodes = 0)")
            return 0
        doc = tune.validate(spec, out, state, programs, progress)
    for name in ("defaults", "tuned"):
        r = doc[name]
        print(f"{name:9s} held {r['held']:.3f} [{r['held_ci_low']:.3f}, {r['held_ci_high']:.3f}]  within bounds "
              f"{r['within_bounds']:.3f} [{r['within_bounds_ci_low']:.3f}, {r['within_bounds_ci_high']:.3f}]  score "
              f"{r['score']:.4f} [{r['score_ci'][0]:.4f}, {r['score_ci'][1]:.4f}]  "
              + ", ".join(f"{k}={v:.6g}" for k, v in r["values"].items()))
    lo, hi = doc["score_gain_ci"]
    print(f"score gain (tuned - defaults, paired over {doc['tuned']['n_grasped']} episodes of seed "
          f"{doc['validation_seed']}): {doc['score_gain']:.4f} [{lo:.4f}, {hi:.4f}]; "
          + ("the tuned values win: wrote proposed.toml" if doc["tuned_wins"]
             else "no significant gain: the defaults stay"))
    print(f"wrote {out}/state.json, history.csv, learning_curve.png, report.json")
    return 0


def _plot(args) -> int:
    store = Path(args.dir)
    if not (store / "summary.parquet").is_file():
        raise ConfigError(f"{store} is not a finished sweep store (no summary.parquet)")
    picks = []
    for t in args.trace:
        try:
            p, e = (int(x) for x in t.split(":"))
        except ValueError:
            raise ConfigError(f"--trace {t!r}: expected POINT:EPISODE, e.g. 0:3") from None
        picks.append((p, e))
    experiments.check_store_episodes(store, picks)  # before anything is drawn
    paths = figures.plot_sweep(store)
    if picks:
        enable_compilation_cache()
        paths += experiments.trace_sweep_episodes(store, picks)
    for p in paths:
        print(f"wrote {p}")
    return 0


def _render(args) -> int:
    cfg = resolve_impl(load_config(args.config, args.set))
    path = render_scene(cfg, Path(args.out), width=args.width, height=args.height)
    print(f"wrote {path}")
    return 0


def _replay(args) -> int:
    path, n = replay(Path(args.dir), args.episode, Path(args.out), width=args.width, height=args.height)
    print(f"wrote {path} ({n} frames)")
    return 0


def _bench(args) -> int:
    cfg = resolve_impl(load_config(args.config, args.set))
    enable_compilation_cache()
    print(f"bench on {jax.devices()[0].device_kind} ({jax.default_backend()}), {len(jax.devices())} device(s)")
    run_id = datetime.datetime.now().isoformat(timespec="seconds")
    rows = bench.run_bench(cfg, args.mode, args.impl, args.batch, args.repeats,
                           on_rows=lambda rows: bench.write_results(rows, args.set, Path(args.out), run_id))
    path = bench.write_results(rows, args.set, Path(args.out), run_id)
    print(bench.table(rows))
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mjx-regrasp", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    def resumable(sp, what):
        sp.add_argument("--out", required=True)
        sp.add_argument("--resume", action="store_true", help=f"continue an interrupted {what} in --out")
        sp.add_argument("--no-progress", action="store_true")

    def common(sp):
        sp.add_argument("--config", help="TOML file (defaults are used where it is silent)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="dotted override, e.g. --set noise.force_std_n=0.2 (repeatable)")

    hp = sub.add_parser("hold", help="batched grasp, release and hold; prints a sensor summary")
    common(hp)
    hp.add_argument("--out", help="directory for hold_summary.csv and hold.json")
    hp.set_defaults(func=_hold)
    ep = sub.add_parser("episode", help="run a batch of full episodes, or one of a sweep store again "
                                        "(--from-store); writes metrics.json and plots")
    common(ep)
    ep.add_argument("--out", required=True)
    ep.add_argument("--from-store", metavar="DIR", help="a sweep store: re-run one of its episodes exactly")
    ep.add_argument("--point", type=int, help="with --from-store: the point")
    ep.add_argument("--episode", type=int, help="with --from-store: the episode index")
    ep.set_defaults(func=_episode)
    xp = sub.add_parser("reproduce", help="the paper's figures (fig5, fig6, fig7), or all: those and every "
                                          "shipped sweep, the results docs/results.md lists")
    common(xp)
    xp.add_argument("figure", choices=["fig5", "fig6", "fig7", "all"])
    xp.add_argument("--out", required=True, help="the figure's folder; with all, the folder of one per result")
    xp.add_argument("--only", nargs="+", metavar="NAME", help="with all: these results alone (fig5, paper, ...)")
    xp.add_argument("--no-progress", action="store_true")
    xp.set_defaults(func=_reproduce)
    sp = sub.add_parser("sweep", help="run a sweep file into a resumable results store")
    sp.add_argument("file")
    sp.add_argument("--config", help="TOML file of base config defaults; the sweep file's [base] and --set "
                                     "override it")
    resumable(sp, "sweep")
    sp.add_argument("--coordinator", help="multi-host: HOST:PORT of process 0 (jax.distributed.initialize)")
    sp.add_argument("--num-processes", type=int, default=1)
    sp.add_argument("--process-id", type=int, default=0)
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config key sets the base config (--set sim.impl=warp, --set gait.cycles=2); "
                         "a sweep-file key keeps its name (--set episodes_per_point=8, seed, chunk_size)")
    sp.set_defaults(func=_sweep)
    bk = sub.add_parser("benchmark", help="the shipped benchmark: episodes drawn from one distribution of objects, "
                                          "tasks and sensing; held / within-bounds / no-grasp by stratum")
    bk.add_argument("--file", default=str(benchmark.BENCHMARK_FILE), help="the benchmark's sweep file")
    bk.add_argument("--config", help="TOML file of base config defaults (the controller to benchmark)")
    resumable(bk, "benchmark")
    bk.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="as for sweep: --set seed=0 (the tuning seed), --set episodes_per_point=64, "
                         "--set controller.grip_force_n=2.5")
    bk.set_defaults(func=_benchmark)
    tp = sub.add_parser("tune", help="choose traced controller values by evolution strategies on batched noisy "
                                     "episodes (a tune file: sweeps/tune.toml); tuned against defaults on the "
                                     "validation seed")
    tp.add_argument("file")
    resumable(tp, "tune")
    tp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a tune-file key (--set iterations=4, pairs, episodes, sigma, seed), or a config key of "
                         "the distribution's base (--set sim.impl=jax) or its chunk_size")
    tp.set_defaults(func=_tune)
    pp = sub.add_parser("plot", help="plots of a sweep store: metrics vs axes, traces of chosen episodes "
                                     "(the store's config: no --config)")
    pp.add_argument("dir")
    pp.add_argument("--trace", action="append", default=[], metavar="POINT:EPISODE",
                    help="re-simulate and trace this episode (repeatable)")
    pp.set_defaults(func=_plot)
    bp = sub.add_parser("bench", help="closed loop vs physics ceiling throughput; writes a results file")
    common(bp)
    bp.add_argument("--mode", nargs="+", default=["closed_loop", "ceiling"], choices=bench.MODES)
    bp.add_argument("--impl", nargs="+", default=["jax"], choices=["jax", "warp", "mujoco"],
                    help="mujoco: C MuJoCo around the batched controller (modes closed_loop and logged)")
    bp.add_argument("--batch", nargs="+", type=int, default=[8], help="episodes per call, 1 to 65536")
    bp.add_argument("--repeats", type=int, default=1, help="timed calls after the compiling one (best kept)")
    bp.add_argument("--out", default="benchmarks/results", help="folder for <device>-<date>.json")
    bp.set_defaults(func=_bench)
    rp = sub.add_parser("render", help="render the scene at the initial grasp to a PNG (headless)")
    common(rp)
    rp.add_argument("--out", default="docs/scene.png")
    rp.add_argument("--width", type=int, default=960)
    rp.add_argument("--height", type=int, default=720)
    rp.set_defaults(func=_render)
    vp = sub.add_parser("replay", help="render one logged episode to an mp4 (or GIF), headless (the log's "
                                       "config: no --config)")
    vp.add_argument("dir", help="a folder of `mjx-regrasp episode ... --set episode.log_qpos=true`")
    vp.add_argument("--episode", type=int, default=0)
    vp.add_argument("--out", required=True, help="FILE.mp4 (needs the [video] extra) or FILE.gif")
    vp.add_argument("--width", type=int, default=640)
    vp.add_argument("--height", type=int, default=480)
    vp.set_defaults(func=_replay)
    return p


def main(argv=None) -> int:
    """Every user error (a bad key, value, file, folder or size) exits 2 with one message and
    nothing written; argparse's own usage errors exit 2 too."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ModelError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an --out that cannot be written, a file that cannot be read
        print(f"error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
