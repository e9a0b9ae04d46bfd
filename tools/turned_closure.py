"""Whether a benchmark store's drops follow the thumb's three-finger set leaving its friction
cone as the object turns: for every episode with a grasp, the planned forces of the set that
holds the object in a thumb visit (fore, middle and ring fingers: the thumb left out), with
the fingertips at the grasp's palm-frame directions (where RETURN brings them back) and the
object turned as at the start of each gait cycle (k x len(gait.order) steps, k < gait.cycles),
as a fraction of the cone's half angle (grasp_synthesis.set_closure); then held
against the worst of those fractions. A sphere's fraction is the same at every turn; a
non-round object presents other normals at the same directions once it has turned.

  .venv/bin/python tools/turned_closure.py STORE_DIR [--every]

STORE_DIR: a benchmark store (`mjx-regrasp benchmark --out DIR`); the grasps are those of the
code checked out (scene.grasp_for, kept on disk by world/grasp_cache.py).
"""

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_regrasp.config import FINGERS, GraspConfig
from mjx_regrasp.study import experiments
from mjx_regrasp.world import grasp_synthesis, scene

MARGIN = GraspConfig().cone_fraction  # grasp synthesis's default closure margin
BANDS = ((0.0, MARGIN), (MARGIN, 1.0), (1.0, math.inf))  # inside the margin, up to the cone's edge, past it


def thumb_set_fractions(cfg, grasp) -> list[float]:
    """Per gait cycle k, the thumb's set's worst planned-force angle over the cone's half angle
    with the object turned by k x len(order) x the rotation step."""
    el = float(grasp.margins.get("elevation_rad", 0.0))
    step = cfg.gait.rotation_step_rad * len(cfg.gait.order)
    out = []
    for k in range(max(cfg.gait.cycles, 1)):
        pts, nrm = grasp_synthesis.contacts(cfg, grasp.azimuth_rad,
                                            grasp_synthesis.turned(grasp.object_quat_palm, k * step), el)
        fraction, _ = grasp_synthesis.set_closure(cfg, pts, nrm)
        out.append(float(fraction[FINGERS.index("th")]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store", type=Path)
    ap.add_argument("--every", action="store_true", help="print every episode's fractions")
    args = ap.parse_args()
    df = pd.read_parquet(args.store / "episodes.parquet")
    cfgs = experiments.store_episode_configs(args.store)
    if cfgs is None:
        raise SystemExit(f"{args.store}: its sweep draws no per-episode objects or tasks ([randomize])")
    rows = []
    for r in df[~df.no_grasp].itertuples():
        cfg = cfgs[(r.point, r.episode)]
        fr = thumb_set_fractions(cfg, scene.grasp_for(cfg))
        rows.append({"point": r.point, "episode": r.episode, "shape": cfg.object.shape, "cycles": cfg.gait.cycles,
                     "held": not r.dropped, "regrasps": r.regrasps_completed, "worst": max(fr),
                     "by_cycle": np.round(fr, 2).tolist()})
    t = pd.DataFrame(rows)
    if args.every:
        print(t.to_string(index=False))
    for name, sub in (("every episode with a grasp", t), ("more than one gait cycle", t[t.cycles > 1])):
        print(f"{name}:")
        for lo, hi in BANDS:
            s = sub[(sub.worst >= lo) & (sub.worst < hi)]
            print(f"  the thumb's set at worst {lo:.2f}-{hi:.2f} of its cone: {len(s):3d} episodes, "
                  f"held {int(s.held.sum())}")


if __name__ == "__main__":
    main()
