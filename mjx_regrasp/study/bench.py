"""`mjx-regrasp bench`: throughput of the closed loop against its physics ceiling, measured
in one process on this machine, written to benchmarks/results/<device>-<date>.json.

Modes (a "step" is one physics step of one episode: control cycles x substeps):
  closed_loop      the episode program sweeps run (runtime.program, no log brought back)
  logged           the same with the decimated log returned (what run_batch does)
  controller       sensors + controller alone on a fixed physics state, as many cycles
  ceiling          the same scene, substeps, actuation and contacts with constant servo
                   targets, the weld released after the fixed phase: no controller,
                   sensors or logs (what the closed loop cannot beat)
  replay           the closed loop's own physics: the servo targets it sent each cycle,
                   stepped again with no controller (its fingers move and press: the steps
                   cost more than the ceiling's held ones); its row's replay_qpos_gap is how
                   far the replay ends from where the loop ended
  mujoco_rollout   C MuJoCo, `mujoco.rollout` on all host cores, the same open loop
  sequential       C MuJoCo driven by the jitted controller one cycle at a time
                   (mujoco_driver, one episode)

Per cycle, `closed_loop` - `replay` is what the controller, sensors and scoring cost,
`replay` - `ceiling` what the moving fingers cost the physics, and `logged` - `closed_loop`
what bringing the log back costs. Timings exclude compilation
(each program runs once to compile, `compile_s`, then `repeats` times, the best kept).
"""

from __future__ import annotations

import datetime
import importlib.util
import json
import os
import platform
import resource
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjx_regrasp.backends import c_mujoco, mjx, runtime
from mjx_regrasp.config import Config, ConfigError, config_from_dict, to_dict
from mjx_regrasp.study.store import git_commit, library_versions, write_json
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode

MODES = ("closed_loop", "logged", "controller", "ceiling", "replay", "mujoco_rollout", "sequential")
MJX_MODES = ("closed_loop", "logged", "controller", "ceiling", "replay")


def peak_memory_bytes() -> int:
    """The device's peak allocation where JAX reports it (GPU), else the process's peak RSS."""
    stats = jax.devices()[0].memory_stats() or {}
    if "peak_bytes_in_use" in stats:
        return int(stats["peak_bytes_in_use"])
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _timed(call, repeats: int) -> tuple[float, float]:
    """(first call s, best of `repeats` later calls s); every call blocks until done."""
    t0 = time.perf_counter()
    jax.block_until_ready(call())
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(call())
        best = min(best, time.perf_counter() - t0)
    return first, best


def ceiling_fn(sc: scene_mod.Scene, n_cycles: int, fixed_cycles: int):
    """n_cycles control cycles of physics alone at the initial servo targets, the weld
    released after fixed_cycles, for a batch of states (scene.open_loop_program): the final qpos."""
    fn = scene_mod.open_loop_program(sc)
    zs, fixed = scene_mod.held_targets(sc, n_cycles, fixed_cycles)
    return lambda d: fn(d, zs, fixed).qpos


def loop_targets_fn(ep: Episode):
    """jit(vmap) of the closed loop (the sweeps' cycle): the servo targets it sent every cycle
    (n_cycles, 14) an episode, what `replay` steps again, and its final qpos."""
    act = ep.scene.index.actuators

    def one(d, e, p):
        cycle = mjx.closed_loop_cycle(ep, p)

        def sent(s, _):
            s = cycle(s, None)[0]
            return s, s.data.ctrl[act]

        def block(s, _):  # the sweeps' loop nest (one scan a log row: XLA-GPU failed on one flat scan)
            return jax.lax.scan(sent, s, None, length=ep.log_every)

        s, targets = jax.lax.scan(block, ep.init(d, e, p), None, length=ep.n_logs)
        return targets.reshape(ep.n_cycles, -1), s.data.qpos

    return jax.jit(jax.vmap(one))


def replay_fn(sc: scene_mod.Scene, targets: jax.Array, fixed_cycles: int):
    """The closed loop's physics again: each episode's own servo targets (batch, cycles, 14),
    the weld released after fixed_cycles, no controller: the final qpos."""
    fn = scene_mod.open_loop_program(sc, own_targets=True)
    fixed = jnp.arange(targets.shape[1]) < fixed_cycles
    return lambda d: fn(d, targets, fixed).qpos


def controller_fn(ep: Episode, n_cycles: int):
    """jit(vmap) of n_cycles of sensors + controller on the initial physics state."""

    def one(d, e, p):
        s0 = ep.init(d, e, p)

        def cycle(s, t):
            dec, z = ep.control(s._replace(t=t), p)
            return s._replace(ctrl=dec.ctrl, sensors=dec.sensors), z

        return jax.lax.scan(cycle, s0, jnp.arange(n_cycles))[1][-1]

    return jax.jit(jax.vmap(one))


def _row(mode, impl, batch, cfg, ep, first_s, run_s, episodes=None):
    episodes = batch if episodes is None else episodes
    steps = episodes * ep.n_cycles * cfg.sim.substeps
    return {"mode": mode, "impl": impl, "batch": batch, "steps_per_s": steps / run_s,
            "episodes_per_s": episodes / run_s, "compile_s": max(first_s - run_s, 0.0), "run_s": run_s,
            "peak_memory_bytes": peak_memory_bytes(), "cycles": ep.n_cycles, "substeps": cfg.sim.substeps,
            "device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(), "commit": git_commit()}


def bench_mjx(cfg: Config, mode: str, batch: int, repeats: int = 1) -> dict:
    p = params_mod.from_config(cfg)
    idx = np.arange(batch)
    if mode in ("closed_loop", "logged"):
        prog = runtime.program([cfg], runtime.padded_size(batch), with_log=mode == "logged")
        pb = params_mod.broadcast(p, batch)
        first, run = _timed(lambda: runtime.execute(prog, idx, pb, [0] * batch), repeats)
        row = _row(mode, cfg.sim.impl, batch, cfg, prog.episode, first, run)
        if cfg.sim.impl == "mujoco":
            row["split_s"] = mujoco_split(prog, idx, pb)
        return row
    if cfg.sim.impl == "mujoco":
        raise ConfigError(f"bench: mode {mode!r} needs an MJX impl (jax or warp); C MuJoCo's open loop is "
                          "mode mujoco_rollout, its closed loop mode closed_loop")
    sc = scene_mod.make_scene(cfg)
    ep = Episode(sc, cfg)
    d0 = scene_mod.reset(sc, batch)
    if mode == "ceiling":
        fn = ceiling_fn(sc, ep.n_cycles, ep.schedule.fixed)
        first, run = _timed(lambda: fn(d0), repeats)
    elif mode == "replay":
        targets, loop_qpos = loop_targets_fn(ep)(d0, jnp.asarray(idx), params_mod.broadcast(p, batch))
        fn = replay_fn(sc, targets, ep.schedule.fixed)
        first, run = _timed(lambda: fn(d0), repeats)
        row = _row(mode, cfg.sim.impl, batch, cfg, ep, first, run)
        # how far the replay ends from where the loop ended (another program: float rounding, which contact
        # amplifies over long runs)
        row["replay_qpos_gap"] = float(np.abs(np.asarray(fn(d0)) - np.asarray(loop_qpos)).max())
        return row
    elif mode == "controller":
        fn = controller_fn(ep, ep.n_cycles)
        pb = params_mod.broadcast(p, batch)
        first, run = _timed(lambda: fn(d0, jnp.asarray(idx), pb), repeats)
    else:
        raise ConfigError(f"bench: mode {mode!r} is not an MJX mode {MJX_MODES}")
    return _row(mode, cfg.sim.impl, batch, cfg, ep, first, run)


def mujoco_split(prog, episodes, params) -> dict[str, float]:
    """One more run of C MuJoCo's closed loop, its wall seconds by stage of the control cycle
    (c_mujoco.STAGES: the controller's compute, physics threads, reading the states, dispatch)."""
    timings: dict[str, float] = {}
    prog.driver.run(episodes, params, [0] * len(episodes), prog.with_log, timings=timings)
    return {k: timings.get(k, 0.0) for k in c_mujoco.STAGES}


def rollout_start(sc: scene_mod.Scene, batch: int) -> tuple[np.ndarray, mujoco.MjData]:
    """`mujoco.rollout`'s start at the welded grasp: the FULLPHYSICS state of `batch` episodes
    (batch, nstate), and the reset MjData it was read from (its ctrl: the grasp's targets)."""
    md0 = scene_mod.mj_reset(sc)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(sc.mj_model, spec))
    mujoco.mj_getState(sc.mj_model, md0, state0, spec)
    return np.tile(state0, (batch, 1)), md0


def bench_mujoco_rollout(cfg: Config, batch: int, repeats: int = 1, nthread: int | None = None) -> dict:
    """C MuJoCo on every host core: the fixed phase with the weld on, then released, at the
    initial servo targets (open loop), `batch` episodes."""
    sc = scene_mod.make_scene(cfg)
    ep = Episode(sc, cfg)
    m = sc.mj_model
    nthread = nthread or os.cpu_count() or 1
    states, md0 = rollout_start(sc, batch)
    ctrl = np.tile(md0.ctrl, (batch, 1, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    n_fixed = ep.schedule.fixed * cfg.sim.substeps
    n_free = (ep.n_cycles - ep.schedule.fixed) * cfg.sim.substeps

    def run():
        for d in datas:
            d.eq_active[sc.index.hold_weld] = 1
        out, _ = mj_rollout.rollout(m, datas, states, ctrl, nstep=max(n_fixed, 1))
        for d in datas:
            d.eq_active[sc.index.hold_weld] = 0
        out, _ = mj_rollout.rollout(m, datas, out[:, -1], ctrl, nstep=n_free)
        return out[:, -1]

    first, best = _timed(run, repeats)
    row = _row("mujoco_rollout", "mujoco", batch, cfg, ep, first, best)
    row["threads"] = nthread
    return row


def bench_sequential(cfg: Config, repeats: int = 1) -> dict:
    sc = scene_mod.make_scene(cfg)
    ep = Episode(sc, cfg)
    p = params_mod.from_config(cfg)
    first, run = _timed(lambda: c_mujoco.run_episode(ep, 0, p)[0].score, repeats)
    return _row("sequential", "mujoco", 1, cfg, ep, first, run)


def cannot_run(mode: str, impl: str) -> str | None:
    """Why `impl` cannot run `mode` here (None: it can)."""
    if impl == "mujoco" and mode in ("ceiling", "controller", "replay"):
        return ("needs an MJX impl (jax or warp); C MuJoCo's open loop is mode mujoco_rollout, its loop's own "
                "physics tools/loop_split.py")
    if impl == "warp" and importlib.util.find_spec("warp") is None:
        return "warp-lang is not installed"
    return None


def skipped_row(mode: str, impl: str, batch: int, why: str) -> dict:
    return {"mode": mode, "impl": impl, "batch": batch, "skipped": why, "device": str(jax.devices()[0].device_kind),
            "backend": jax.default_backend(), "commit": git_commit()}


def run_bench(cfg: Config, modes, impls, batches, repeats: int = 1, progress=print, on_rows=None) -> list[dict]:
    """Every (mode, impl, batch) row; `on_rows(rows)` after each one (the CLI rewrites the results
    file then, so a run stopped by a time limit keeps what it measured). A mode that an impl
    cannot run gets a row that says why (`skipped`) instead of stopping the rest."""
    bad = sorted(set(modes) - set(MODES))
    if bad:
        raise ConfigError(f"bench: unknown mode {bad[0]!r}; choose from {list(MODES)}")
    if any(b < 1 for b in batches):
        raise ConfigError(f"bench: batches must be >= 1, got {list(batches)}")
    rows = []
    for mode in modes:
        if mode == "sequential":
            rows.append(bench_sequential(cfg, repeats))
        elif mode == "mujoco_rollout":
            rows += [bench_mujoco_rollout(cfg, b, repeats) for b in batches]
        else:
            for impl in impls:
                c = config_from_dict(to_dict(cfg), [f"sim.impl={impl}"])
                for b in batches:
                    why = cannot_run(mode, impl)
                    rows.append(skipped_row(mode, impl, b, why) if why else bench_mjx(c, mode, b, repeats))
                    progress(format_row(rows[-1]))
                    if on_rows:
                        on_rows(rows)
        if mode in ("sequential", "mujoco_rollout"):
            progress(format_row(rows[-1]))
            if on_rows:
                on_rows(rows)
    return rows


def format_row(r: dict) -> str:
    if "skipped" in r:
        return f"{r['mode']:15s} {r['impl']:7s} {r['batch']:7d}  skipped: {r['skipped']}"
    return (f"{r['mode']:15s} {r['impl']:7s} {r['batch']:7d} {r['steps_per_s']:14,.0f} {r['episodes_per_s']:12.3f} "
            f"{r['compile_s']:9.1f} {r['peak_memory_bytes'] / 2**20:10.0f}")


def table(rows: list[dict]) -> str:
    """The rows, then closed_loop as a share of its ceiling at every (impl, batch) with both (C
    MuJoCo's: mujoco.rollout), with C MuJoCo's loop time by stage."""
    head = (f"{'mode':15s} {'impl':7s} {'batch':>7s} {'steps/s':>14s} {'episodes/s':>12s} {'compile_s':>9s} "
            f"{'peak MiB':>10s}")
    lines = [head] + [format_row(r) for r in rows]
    by = {(r["mode"], r["impl"], r["batch"]): r for r in rows if "skipped" not in r}
    shares = []
    for (mode, impl, b), r in sorted(by.items()):
        if mode != "closed_loop":
            continue
        ceil = by.get(("mujoco_rollout", "mujoco", b) if impl == "mujoco" else ("ceiling", impl, b))
        split = r.get("split_s")
        if not ceil and not split:
            continue
        of = ("of mujoco.rollout's open loop" if impl == "mujoco" else "of the ceiling") if ceil else ""
        shares.append(f"  {impl:5s} batch {b:6d}: closed loop "
                      + (f"{r['steps_per_s'] / ceil['steps_per_s']:6.1%} {of}" if ceil else ""))
        ctl = by.get(("controller", impl, b))
        if ceil and ctl:
            # one control cycle of one episode, amortised over the batch
            per = {k: 1e6 * r["substeps"] / by[(k, impl, b)]["steps_per_s"]
                   for k in ("ceiling", "controller", "closed_loop")}
            shares[-1] += (f"; per control cycle and episode: physics {per['ceiling']:.2f} us, "
                           f"sensors+controller alone {per['controller']:.2f} us, "
                           f"closed loop {per['closed_loop']:.2f} us")
        if split:
            total = sum(split.values())
            shares[-1] += "; loop time by stage: " + ", ".join(f"{k} {v / total:.0%}" for k, v in split.items())
        replay = by.get(("replay", impl, b))
        if replay:
            own = replay["steps_per_s"]
            shares[-1] += (f"; its own physics replayed {own / ceil['steps_per_s']:.1%} of the ceiling, " if ceil
                           else "; ") + f"the closed loop {r['steps_per_s'] / own:.1%} of it"
        logged = by.get(("logged", impl, b))
        if logged:
            shares[-1] += f"; with the log {logged['steps_per_s'] / r['steps_per_s']:.1%} of the closed loop"
    if shares:
        lines += ["", "shares:"] + shares
    return "\n".join(lines)


def results_path(out_dir: Path) -> Path:
    device = str(jax.devices()[0].device_kind).replace(" ", "_").replace("/", "_")
    return Path(out_dir) / f"{device}-{datetime.date.today().isoformat()}.json"


def write_results(rows: list[dict], cfg_overrides, out_dir: Path, run_id: str | None = None) -> Path:
    """Write `rows` into <device>-<date>.json, keeping the rows of the day's other runs (a
    second bench command the same day adds to the file instead of replacing it). Each row
    carries its run's id and `--set` overrides; a later call with the same `run_id` (the
    progress saves of one command) replaces that run's rows."""
    path = results_path(out_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    run_id = datetime.datetime.now().isoformat(timespec="seconds") if run_id is None else run_id
    kept = []
    if path.is_file():
        try:
            kept = [r for r in json.loads(path.read_text()).get("rows", []) if r.get("run") != run_id]
        except (json.JSONDecodeError, AttributeError) as e:
            raise ConfigError(f"{path} exists but is not a bench results file ({e}); "
                              "move it or pick another --out") from e
    new = [{**r, "run": run_id, "overrides": list(cfg_overrides)} for r in rows]
    write_json(path, {"rows": kept + new, "overrides": list(cfg_overrides), "host": platform.node(),
                      "python": platform.python_version(), **library_versions(),
                      "cpu_count": os.cpu_count(), "commit": git_commit()})
    return path
