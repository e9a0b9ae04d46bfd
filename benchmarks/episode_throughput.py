"""Closed-loop episode throughput: MJX (jax and/or warp) at several batch sizes, and the
C MuJoCo sequential driver as the baseline. Prints a table and writes a JSON results file.

    python benchmarks/episode_throughput.py --impl jax warp --batch 64 1024 --out results.json
        [--set gait.max_visits=1] [--mujoco]

Timing excludes compilation (each configuration is run once to compile, then timed).
A "step" is one physics step of one episode (control cycles x substeps).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import numpy as np

from mjx_regrasp import episode, mujoco_driver, runtime, scene
from mjx_regrasp import params as params_mod
from mjx_regrasp.config import load_config


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--impl", nargs="+", default=["jax"])
    p.add_argument("--batch", nargs="+", type=int, default=[8])
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--mujoco", action="store_true", help="also time the C MuJoCo driver (one episode)")
    p.add_argument("--out", default="episode_throughput.json")
    a = p.parse_args(argv)
    runtime.enable_compilation_cache()
    rows = []
    for impl in a.impl:
        cfg = load_config(overrides=[*a.set, f"sim.impl={impl}"])
        p = params_mod.from_config(cfg)
        for b in a.batch:
            # the program sweeps run: per-episode params, no log brought back
            prog = runtime.program([cfg], runtime.padded_size(b), with_log=False)
            ep = prog.episode
            idx, rows_b = np.arange(b), [0] * b
            t0 = time.perf_counter()
            runtime.execute(prog, idx, params_mod.broadcast(p, b), rows_b)
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            acc, _ = runtime.execute(prog, idx, params_mod.broadcast(p, b), rows_b)
            run_s = time.perf_counter() - t0
            m = episode.metrics(acc, cfg)
            steps = b * ep.n_cycles * cfg.sim.substeps
            rows.append({"impl": impl, "batch": b, "cycles": ep.n_cycles, "first_call_s": compile_s, "run_s": run_s,
                         "episodes_per_s": b / run_s, "steps_per_s": steps / run_s,
                         "dropped": int(np.sum(m["dropped"])), "meets_bounds": float(np.mean(m["meets_bounds"]))})
            print(rows[-1], flush=True)
    if a.mujoco:
        cfg = load_config(overrides=a.set)
        sc = scene.make_scene(cfg)
        ep = episode.Episode(sc)
        p = params_mod.from_config(cfg)
        mujoco_driver.run_episode(ep, 0, p)  # compile the jitted controller
        t0 = time.perf_counter()
        final, _ = mujoco_driver.run_episode(ep, 0, p)
        run_s = time.perf_counter() - t0
        m = episode.metrics(final, cfg)
        rows.append({"impl": "c-mujoco (sequential, jitted controller)", "batch": 1, "cycles": ep.n_cycles,
                     "run_s": run_s, "episodes_per_s": 1 / run_s,
                     "steps_per_s": ep.n_cycles * cfg.sim.substeps / run_s, "dropped": int(m["dropped"]),
                     "meets_bounds": float(m["meets_bounds"])})
        print(rows[-1], flush=True)
    info = {"device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(),
            "host": platform.node(), "python": platform.python_version(), "jax": jax.__version__,
            "overrides": a.set, "rows": rows}
    with open(a.out, "w") as f:
        json.dump(info, f, indent=1)
    print(f"\n{'impl':42s} {'batch':>6s} {'episodes/s':>11s} {'steps/s':>12s} {'dropped':>8s}")
    for r in rows:
        print(f"{r['impl']:42s} {r['batch']:6d} {r['episodes_per_s']:11.2f} {r['steps_per_s']:12.0f} {r['dropped']:8d}")
    print(f"device: {info['device']} ({info['backend']}); wrote {a.out}")


if __name__ == "__main__":
    main()
