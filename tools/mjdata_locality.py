"""Whether the C MuJoCo driver's physics stage is bound by memory locality: the same episodes
stepped cycle by cycle from a thread pool, once with one MjData an episode (the driver's way)
and once with one MjData a thread, each episode's state swapped in and out with
mj_setState / mj_getState (mjSTATE_INTEGRATION) and the fields the sensors read copied out.
Both give the same trajectories (the final qpos is compared); the steps/s say which is faster
on this machine's cores.

  .venv/bin/python tools/mjdata_locality.py --batch 64 1024 --threads 16 --cycles 30
"""

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from loop_split import physics_alone  # tools/, beside this script

from mjx_regrasp.backends.c_mujoco import MjView, step_episode
from mjx_regrasp.config import load_config
from mjx_regrasp.world import scene as scene_mod

SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
FIXED_CYCLES = 10  # welded first, as an episode starts


def per_episode(sc, targets, nthread):
    """The driver's way, one MjData an episode (loop_split's physics stage): (wall s, final qpos)."""
    wall, _, datas = physics_alone(sc, FIXED_CYCLES, targets, nthread)
    return wall, np.stack([d.qpos for d in datas])


def per_thread(sc, targets, nthread):
    """One MjData a thread; each episode's integration state and read fields in arrays."""
    m, n = sc.mj_model, targets.shape[1]
    d0 = scene_mod.mj_reset(sc)
    states = np.tile(_state(m, d0), (n, 1))
    views = {f: np.zeros((n, *getattr(d0, f).shape)) for f in MjView._fields}
    shares = np.array_split(np.arange(n), nthread)
    datas = [scene_mod.mj_reset(sc) for _ in range(nthread)]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(nthread) as pool:
        for t, z in enumerate(targets):
            def physics(k, z=z, fixed=int(t < FIXED_CYCLES)):
                d = datas[k]
                for i in shares[k]:
                    mujoco.mj_setState(m, d, states[i], SPEC)
                    step_episode(m, d, z[i], sc.index.actuators, sc.index.hold_weld, fixed, sc.cfg.sim.substeps)
                    mujoco.mj_getState(m, d, states[i], SPEC)
                    for f, v in views.items():
                        v[i] = getattr(d, f)
            list(pool.map(physics, range(nthread)))
    return time.perf_counter() - t0, views["qpos"]


def _state(m, d):
    s = np.empty(mujoco.mj_stateSize(m, SPEC))
    mujoco.mj_getState(m, d, s, SPEC)
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[64])
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--cycles", type=int, default=30)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    args = ap.parse_args()
    if args.threads < 1 or args.cycles < 1 or min(args.batch) < 1:
        ap.error("--batch, --threads and --cycles must be positive")
    sc = scene_mod.make_scene(load_config(overrides=["sim.impl=mujoco", *args.overrides]))
    rng = np.random.default_rng(0)  # servo targets near the grasp: the fingers move and press
    for n in args.batch:
        targets = sc.ctrl0 + 0.02 * rng.standard_normal((args.cycles, n, len(sc.ctrl0)))
        steps = n * args.cycles * sc.cfg.sim.substeps
        (w_e, q_e), (w_t, q_t) = per_episode(sc, targets, args.threads), per_thread(sc, targets, args.threads)
        print(f"batch {n}, {args.threads} threads: one MjData an episode {steps / w_e:,.0f} steps/s, "
              f"one a thread {steps / w_t:,.0f} steps/s; the same trajectories: {np.array_equal(q_e, q_t)}")


if __name__ == "__main__":
    main()
