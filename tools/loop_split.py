"""Where a C MuJoCo closed-loop control cycle goes, against C MuJoCo's own speed: the closed
loop with its time by stage, the controller alone (its compiled cycle program on a fixed
state, wall and CPU seconds a call), the loop's own physics alone (the servo targets the
closed loop sent, stepped again cycle by cycle: as the driver steps them, on `mujoco.batch`'s
threads, and by a Python thread pool over one MjData an episode, where the GIL sits between
the episodes' calls), and `mujoco.rollout`'s open loop (bench's mujoco_rollout: constant
targets).

  .venv/bin/python tools/loop_split.py --batch 64 --set gait.max_visits=1 [--threads 1 2 4] [--out FILE.json]

The physics of the closed loop is not the open loop's: its fingers move and press, and its
steps cost more. On a 2-core CPU the controller and the physics threads share the same
cores, so the loop cannot beat the sum of their CPU time divided by the cores.
"""

import argparse
import json
import os
import resource
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjx_regrasp.backends import c_mujoco
from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import load_config
from mjx_regrasp.study import bench
from mjx_regrasp.study.store import git_commit
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class Recorder:
    """The driver's cycle program, keeping each call's servo targets (block 0's)."""

    def __init__(self, cycle):
        self.cycle, self.targets = cycle, []

    def __call__(self, *args):
        out = self.cycle(*args)
        self.targets.append(np.asarray(out[-1]))
        return out


def best_of(repeats, run, *args, **kw):
    """The fastest of `repeats` runs of `run(*args, **kw)`, each returning (wall s, ...)."""
    return min((run(*args, **kw) for _ in range(repeats)), key=lambda r: r[0])


def closed_loop(driver, batch, params):
    timings: dict = {}
    t0, c0 = time.perf_counter(), cpu_s()
    driver.run(np.arange(batch), params, [0] * batch, timings=timings)
    return time.perf_counter() - t0, cpu_s() - c0, timings


def controller_alone(driver, scene, params, batch, calls):
    """(wall s, CPU s) a call of the cycle program on the reset state's views."""
    datas = [scene_mod.mj_reset(scene) for _ in range(batch)]
    view = c_mujoco.MjView.stack_fields(c_mujoco.MjView.fields_of(datas))
    carry, z = driver._start(view, np.arange(batch), params, np.stack([scene.ctrl0] * batch))
    p = driver.pack_params(params)
    later = np.asarray(False)
    for _ in range(10):  # warm
        carry, _, z = driver._cycle(carry, view, p, later)
        np.asarray(z)
    t0, c0 = time.perf_counter(), cpu_s()
    for _ in range(calls):
        carry, _, z = driver._cycle(carry, view, p, later)
        np.asarray(z)
    return (time.perf_counter() - t0) / calls, (cpu_s() - c0) / calls


def physics_alone(scene, fixed_cycles, targets, nthread):
    """The targets (cycles, batch, 14) stepped as the driver steps them (`c_mujoco.Physics`:
    mujoco.batch on `nthread` threads), welded for the first `fixed_cycles`: (wall s, CPU s,
    the final qpos)."""
    n_cycles, batch = targets.shape[:2]
    datas = [scene_mod.mj_reset(scene) for _ in range(batch)]
    phys = c_mujoco.Physics([scene.mj_model] * batch, datas, [0] * batch, nthread, scene.index.actuators,
                            scene.index.hold_weld)
    idx = np.arange(batch)
    t0, c0 = time.perf_counter(), cpu_s()
    for t in range(n_cycles):
        phys.step(idx, targets[t], int(t < fixed_cycles), scene.cfg.sim.substeps)
    return time.perf_counter() - t0, cpu_s() - c0, phys.view(idx).qpos


def physics_by_pool(scene, fixed_cycles, targets, nthread):
    """The same targets on one MjData an episode, `mujoco.mj_step` from a Python thread pool
    (the GIL between the per-episode calls): (wall s, CPU s, the final qpos), the same values."""
    m, act, weld, sub = scene.mj_model, scene.index.actuators, scene.index.hold_weld, scene.cfg.sim.substeps
    n_cycles, batch = targets.shape[:2]
    datas = [scene_mod.mj_reset(scene) for _ in range(batch)]

    def steps(i, t):
        datas[i].ctrl[act] = targets[t, i]
        datas[i].eq_active[weld] = int(t < fixed_cycles)
        mujoco.mj_step(m, datas[i], nstep=sub)

    shares = np.array_split(np.arange(batch), nthread)
    t0, c0 = time.perf_counter(), cpu_s()
    with ThreadPoolExecutor(nthread) as pool:
        for t in range(n_cycles):
            list(pool.map(lambda ids, t=t: [steps(i, t) for i in ids], shares))
    return time.perf_counter() - t0, cpu_s() - c0, np.stack([d.qpos for d in datas])


def physics_by_rollout(scene, fixed_cycles, targets, nthread):
    """The same targets, one `mujoco.rollout` call a cycle for the whole batch (its C threads
    step every episode without the GIL), each episode's state carried from the call before:
    (wall s, CPU s). Not the loop's values: the FULLPHYSICS state that rollout carries leaves out
    the solver's warm start, which mj_step keeps in each MjData."""
    m, weld, sub = scene.mj_model, scene.index.hold_weld, scene.cfg.sim.substeps
    n_cycles, batch = targets.shape[:2]
    state, d0 = bench.rollout_start(scene, batch)
    ctrl = np.tile(d0.ctrl, (batch, sub, 1))
    act = scene.index.actuators
    datas, models = [mujoco.MjData(m) for _ in range(nthread)], [m] * batch
    out = np.zeros((batch, sub, state.shape[1]))
    sensors = np.zeros((batch, sub, m.nsensordata))
    t0, c0 = time.perf_counter(), cpu_s()
    with mj_rollout.Rollout(nthread=nthread) as pool:
        for t in range(n_cycles):
            for d in datas:
                d.eq_active[weld] = int(t < fixed_cycles)
            ctrl[:, :, act] = targets[t][:, None, :]
            pool.rollout(models, datas, state, ctrl, nstep=sub, skip_checks=True, state=out, sensordata=sensors)
            state = out[:, -1].copy()
    return time.perf_counter() - t0, cpu_s() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=c_mujoco.CONTROLLER_BLOCK)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--repeats", type=int, default=2, help="each stage's best of this many runs")
    ap.add_argument("--threads", type=int, nargs="+", default=[],
                    help="also the physics alone (and by rollout) on each of these thread counts")
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args()
    if not 0 < args.batch <= c_mujoco.CONTROLLER_BLOCK:
        ap.error(f"--batch: 1 to one controller block ({c_mujoco.CONTROLLER_BLOCK}) episodes, got {args.batch}")
    enable_compilation_cache()
    cfg = load_config(overrides=["sim.impl=mujoco", *args.overrides])
    scene = scene_mod.make_scene(cfg)
    ep = Episode(scene, cfg)
    n = args.batch
    nthread = os.cpu_count() or 1
    driver = c_mujoco.BatchDriver(ep, [scene], nthread=nthread)
    params = params_mod.broadcast(params_mod.from_config(cfg), n)
    steps = n * ep.n_cycles * cfg.sim.substeps
    driver._cycle = rec = Recorder(driver._cycle)
    closed_loop(driver, n, params)  # compiles, and records the targets
    driver._cycle = rec.cycle
    targets = np.stack(rec.targets[:ep.n_cycles])[:, :n]
    loop = best_of(args.repeats, closed_loop, driver, n, params)
    ctrl = best_of(args.repeats, controller_alone, driver, scene, params, n, 200)
    fixed = ep.schedule.fixed
    phys = best_of(args.repeats, physics_alone, scene, fixed, targets, nthread)
    phys1 = best_of(args.repeats, physics_alone, scene, fixed, targets, 1)
    pool = best_of(args.repeats, physics_by_pool, scene, fixed, targets, nthread)
    if not np.array_equal(phys[2], pool[2]):
        raise SystemExit("the batch's physics and the per-episode MjData's differ")
    roll = bench.bench_mujoco_rollout(cfg, n, args.repeats)
    by_rollout = best_of(args.repeats, physics_by_rollout, scene, fixed, targets, nthread)
    scaling = {k: {f"{name}_steps_per_s": steps / best_of(args.repeats, run, scene, fixed, targets, k)[0]
                   for name, run in (("physics_alone", physics_alone), ("by_pool", physics_by_pool),
                                     ("by_rollout", physics_by_rollout))}
               for k in args.threads}
    cycles = ep.n_cycles
    wall, cpu, stages = loop
    doc = {
        "batch": n, "cycles": cycles, "substeps": cfg.sim.substeps, "threads": nthread,
        "closed_loop_steps_per_s": steps / wall, "closed_loop_cpu_s_per_cycle": cpu / cycles,
        "closed_loop_ms_per_cycle": 1e3 * wall / cycles,
        "stages_ms_per_cycle": {k: 1e3 * v / cycles for k, v in stages.items()},
        "controller_alone_ms_per_call": 1e3 * ctrl[0], "controller_alone_cpu_ms_per_call": 1e3 * ctrl[1],
        "physics_alone_steps_per_s": steps / phys[0], "physics_alone_cpu_s": phys[1],
        "physics_alone_one_thread_steps_per_s": steps / phys1[0],
        "physics_by_pool_steps_per_s": steps / pool[0],
        "mujoco_rollout_steps_per_s": roll["steps_per_s"],
        "physics_by_rollout_steps_per_s": steps / by_rollout[0], "physics_by_rollout_cpu_s": by_rollout[1],
        "by_threads": scaling,
        # on these cores the loop cannot run faster than the CPU its physics and its controller need
        "cpu_bound_steps_per_s": n * cfg.sim.substeps / ((phys[1] / cycles + ctrl[1]) / nthread),
        "commit": git_commit(), "overrides": args.overrides,
    }
    r = doc["mujoco_rollout_steps_per_s"]
    print(f"batch {n}, {cycles} cycles of {cfg.sim.substeps} substeps, {nthread} physics threads, one a core "
          f"(physics steps/s; % of mujoco.rollout's open loop)")
    loop_sps = doc["closed_loop_steps_per_s"]
    print(f"  closed loop                 {loop_sps:10,.0f}  {loop_sps / r:6.1%}   "
          f"{doc['closed_loop_ms_per_cycle']:.2f} ms a cycle, {1e3 * cpu / cycles:.2f} ms of CPU: "
          + ", ".join(f"{k} {v:.2f}" for k, v in doc["stages_ms_per_cycle"].items()))
    print(f"  controller alone            {doc['controller_alone_ms_per_call']:.2f} ms a call, "
          f"{doc['controller_alone_cpu_ms_per_call']:.2f} ms of CPU")
    for name, key in (("its physics alone", "physics_alone_steps_per_s"),
                      ("  on one thread", "physics_alone_one_thread_steps_per_s"),
                      ("  by a Python thread pool", "physics_by_pool_steps_per_s"),
                      ("  one rollout call a cycle", "physics_by_rollout_steps_per_s"),
                      ("mujoco.rollout open loop", "mujoco_rollout_steps_per_s")):
        print(f"  {name:27s} {doc[key]:10,.0f}  {doc[key] / r:6.1%}")
    print(f"  CPU bound (physics alone + controller alone CPU, over {nthread} cores) "
          f"{doc['cpu_bound_steps_per_s']:,.0f}  {doc['cpu_bound_steps_per_s'] / r:6.1%}")
    for k, v in scaling.items():
        print(f"  {k:3d} threads: " + "; ".join(
            f"{name} {v[f'{key}_steps_per_s']:10,.0f}  {v[f'{key}_steps_per_s'] / r:6.1%}"
            for name, key in (("physics alone", "physics_alone"), ("pool", "by_pool"), ("rollout", "by_rollout"))))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(doc, f, indent=1)


if __name__ == "__main__":
    main()
