"""The C MuJoCo driver's controller cycle program alone (one block of episodes, on the reset
state's views), wall and CPU milliseconds a call, for config variants side by side: which of
the controller's blocks its CPU goes to (the closed loop's bound on many cores is the
controller's CPU plus the physics', tools/loop_split.py).

  .venv/bin/python tools/controller_cost.py [--set KEY=VALUE ...] \\
      [--variant "estimator off: estimator.enabled=false" ...] [--calls 100] [--out FILE.json]

A variant is NAME: KEY=VALUE[, KEY=VALUE ...] over the --set base; the base alone is always
measured first, as "base".
"""

import argparse
import json
import os

from loop_split import best_of, controller_alone

from mjx_regrasp.backends import c_mujoco
from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import load_config
from mjx_regrasp.study.store import git_commit
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode


def parse_variant(text: str) -> tuple[str, list[str]]:
    name, sep, sets = text.partition(":")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"--variant: expected 'NAME: KEY=VALUE, ...', got {text!r}")
    return name.strip(), [s.strip() for s in sets.split(",") if s.strip()]


def cost(overrides: list[str], calls: int, repeats: int) -> dict:
    cfg = load_config(overrides=["sim.impl=mujoco", *overrides])
    scene = scene_mod.make_scene(cfg)
    driver = c_mujoco.BatchDriver(Episode(scene, cfg), [scene], nthread=os.cpu_count() or 1)
    n = c_mujoco.CONTROLLER_BLOCK
    params = params_mod.broadcast(params_mod.from_config(cfg), n)
    wall, cpu = best_of(repeats, controller_alone, driver, scene, params, n, calls)
    return {"overrides": overrides, "ms_per_call": 1e3 * wall, "cpu_ms_per_call": 1e3 * cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--variant", action="append", default=[], type=parse_variant)
    ap.add_argument("--calls", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3, help="the best of this many runs of --calls calls")
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args()
    enable_compilation_cache()
    rows = {}
    print(f"the controller's cycle program alone, one block of {c_mujoco.CONTROLLER_BLOCK} episodes, "
          f"{os.cpu_count()} cores")
    for name, sets in [("base", []), *args.variant]:
        rows[name] = cost([*args.overrides, *sets], args.calls, args.repeats)
        base = rows["base"]["cpu_ms_per_call"]
        r = rows[name]
        print(f"  {name:28s} {r['ms_per_call']:6.2f} ms a call, {r['cpu_ms_per_call']:6.2f} ms of CPU "
              f"({r['cpu_ms_per_call'] - base:+.2f} against the base)", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"rows": rows, "base_overrides": args.overrides, "cores": os.cpu_count(),
                       "block": c_mujoco.CONTROLLER_BLOCK, "commit": git_commit()}, f, indent=1)


if __name__ == "__main__":
    main()
