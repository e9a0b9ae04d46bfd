"""Which of a benchmark store's drawn objects get a grasp, with the code checked out and any
overrides: grasp synthesis alone (scene.grasp_for), no episode run, so a change to the
search or its constraints is measured in minutes against the store's own no-grasp column.

  .venv/bin/python tools/grasp_coverage.py STORE_DIR [--set controller.force_plan=friction ...]

Prints the grasped count against the store's, the benchmark's no-grasp target region
(largest extent <= 6 cm, friction >= 0.5), and every object still refused with its error.
Set MJX_REGRASP_GRASP_CACHE=off to search afresh rather than read the grasp folder.
"""

import argparse
import time
from pathlib import Path

import pandas as pd

from mjx_regrasp.config.io import config_from_dict, to_dict
from mjx_regrasp.study import experiments
from mjx_regrasp.world import grasp_synthesis, scene

TARGET_EXTENT_M, TARGET_FRICTION = 0.06, 0.5  # issue 34's no-grasp target region


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store", type=Path)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    df = pd.read_parquet(args.store / "episodes.parquet")
    cfgs = experiments.store_episode_configs(args.store)
    if cfgs is None:
        raise SystemExit(f"{args.store}: its sweep draws no per-episode objects or tasks ([randomize])")
    t0, rows = time.perf_counter(), []
    for r in df.itertuples():
        cfg = cfgs[(r.point, r.episode)]
        if args.overrides:
            cfg = config_from_dict(to_dict(cfg), args.overrides)
        try:
            scene.grasp_for(cfg)
            error = ""
        except grasp_synthesis.GraspError as e:
            error = str(e)
        rows.append({"point": r.point, "episode": r.episode, "shape": cfg.object.shape,
                     "extent_m": max(cfg.object.half_extents_m) * 2, "friction": cfg.object.friction,
                     "grasp": not error, "store_grasp": not bool(r.no_grasp), "error": error[:100]})
    t = pd.DataFrame(rows)
    region = (t.extent_m <= TARGET_EXTENT_M + 1e-12) & (t.friction >= TARGET_FRICTION)
    print(f"grasped {int(t.grasp.sum())}/{len(t)} (the store: {int(t.store_grasp.sum())}); "
          f"extent <= {TARGET_EXTENT_M * 100:.0f} cm and friction >= {TARGET_FRICTION}: "
          f"no grasp {int((~t.grasp[region]).sum())}/{int(region.sum())} "
          f"(the store: {int((~t.store_grasp[region]).sum())}); {time.perf_counter() - t0:.0f} s")
    refused = t[~t.grasp].sort_values("friction")
    if len(refused):
        print(refused.drop(columns=["grasp"]).round(3).to_string(index=False))


if __name__ == "__main__":
    main()
