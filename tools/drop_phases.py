"""Where a sweep store's dropped episodes went wrong: each re-run exactly from the store
(experiments.store_episode, every fifth cycle logged with qpos), with the gait phase and
active finger of its first orientation error over --error-rad and of the cycle the object
left the hand (at most one fingertip in true contact), the true normal forces and
tangential/normal ratios 20 cycles before that, and the joints within 3 % of a limit then.
The re-run is of the code checked out: at the store's own commit it is the stored episode.

  .venv/bin/python tools/drop_phases.py STORE_DIR --point 0 [--limit 10]
"""

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from limit_check import at_limit, hinge_table  # tools/, beside this script

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import FINGERS
from mjx_regrasp.controller import gait
from mjx_regrasp.study import experiments
from mjx_regrasp.world import scene as scene_mod

LIMIT_FRACTION = 0.03  # of a joint's range: "at a limit"
BEFORE = 4  # logged rows (of 5 cycles) before the drop at which forces and joints are read


def _where(log: dict, k: int) -> str:
    a = int(log["active"][k])
    return f"{FINGERS[a] if a >= 0 else '-'}:{gait.PHASES[int(log['phase'][k])]}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store", type=Path)
    ap.add_argument("--point", type=int, default=0)
    ap.add_argument("--limit", type=int, default=0, help="at most this many episodes (0: all)")
    ap.add_argument("--error-rad", type=float, default=0.05)
    args = ap.parse_args()
    enable_compilation_cache()
    rows = pd.read_parquet(args.store / "episodes.parquet")
    rows = rows[(rows.point == args.point) & rows.dropped & ~rows.no_grasp]
    if args.limit:
        rows = rows.head(args.limit)
    programs = {}
    for _, r in rows.iterrows():
        cfg, _, log = experiments.store_episode(args.store, args.point, int(r.episode),
                                                ["episode.log_every=5", "episode.log_qpos=true"], programs=programs)
        log = {k: v[0] for k, v in log.items()}
        err = log["orientation_error_rad"] > args.error_rad
        gone = log["in_contact"].sum(-1) <= 1
        first = int(np.argmax(err)) if err.any() else len(err) - 1
        drop = int(np.argmax(gone)) if gone.any() else len(gone) - 1
        j = max(drop - BEFORE, 0)
        limits = at_limit(hinge_table(scene_mod.build_mj_model(cfg)), log["qpos"][j], LIMIT_FRACTION)
        ratio = log["true_tangential_n"][j] / np.maximum(log["true_force_n"][j], 1e-3)
        o = cfg.object
        half_mm, step_deg = np.round(np.asarray(o.half_extents_m) * 1e3, 1), np.degrees(cfg.gait.rotation_step_rad)
        print(f"episode {int(r.episode):4d} {o.shape:9s} half extents {half_mm} mm "
              f"{o.mass_kg * 1e3:4.0f} g friction {o.friction:.2f} step {step_deg:+5.1f} deg "
              f"x {cfg.gait.cycles} | error at {int(log['t'][first])} {_where(log, first)}, "
              f"gone at {int(log['t'][drop])} {_where(log, drop)}, {int(r.regrasps_completed)} regrasps | "
              f"true force {np.round(log['true_force_n'][j], 2)} N, t/f {np.round(ratio, 2)}, "
              f"at a limit {limits or '-'}", flush=True)


if __name__ == "__main__":
    main()
